"""Deprecated: ``python -m tdcr_twin.model`` is now ``python -m tdcr_twin.sim.model`` (the
MJCF generator moved into ``tdcr_twin/sim/``, docs/architecture.md); this module says so and
runs it."""

import sys

if __name__ == "__main__":
    from tdcr_twin.sim.model import main

    print("python -m tdcr_twin.model is deprecated: use python -m tdcr_twin.sim.model", file=sys.stderr)
    raise SystemExit(main())
