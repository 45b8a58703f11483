"""Where the tests find the reference and measured data, and what they do when it is missing.

The data ship in ``../shared/data`` beside the repository, not in the package. A checkout
without them skips the tests that read them, with the path in the reason; CI sets
``TDCR_TWIN_REQUIRE_DATA=1`` (``.ci/run``), and then a missing folder fails those tests
instead, so that they cannot pass unseen."""

import os
from pathlib import Path

import pytest

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "opencr-ftdcr"


def missing(path: Path, what: str):
    """Skip (or, with TDCR_TWIN_REQUIRE_DATA set, fail) the calling test: ``what`` is not at ``path``."""
    reason = f"{what} not found at {path} (../shared/data beside the repository)"
    if os.environ.get("TDCR_TWIN_REQUIRE_DATA"):
        pytest.fail(reason + "; TDCR_TWIN_REQUIRE_DATA is set, so this is an error")
    pytest.skip(reason)
