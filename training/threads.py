"""The thread variables of the training scripts: one OpenMP/BLAS thread unless the shell sets
others. NumPy's OpenBLAS pool is sized by them when NumPy loads and never resized, so a
script sets them first, when it runs as a script (``if __name__ == "__main__"``), not when
it is imported: a module that imports it keeps its process's settings."""

from __future__ import annotations

import os

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def one_thread_by_default() -> None:
    """Set each of ``THREAD_VARS`` that the environment does not set to 1 (before NumPy loads)."""
    for var in THREAD_VARS:
        os.environ.setdefault(var, "1")
