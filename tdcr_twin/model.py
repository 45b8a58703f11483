"""Deprecated: the MJCF generator moved to ``tdcr_twin.sim.model`` (docs/architecture.md).
``python -m tdcr_twin.model`` says so and runs ``python -m tdcr_twin.sim.model``; an import of
this module warns and hands on its names."""

import sys
import warnings

from .sim.model import *  # noqa: F401,F403
from .sim.model import __all__, main  # noqa: F401

if __name__ == "__main__":
    print("python -m tdcr_twin.model is deprecated: use python -m tdcr_twin.sim.model", file=sys.stderr)
    raise SystemExit(main())
warnings.warn("tdcr_twin.model moved to tdcr_twin.sim.model", DeprecationWarning, stacklevel=2)
