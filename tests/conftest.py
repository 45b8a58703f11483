"""Test set-up: render offscreen through EGL, whichever test file imports mujoco first (the
package's one import-time setting, made here before any test module is imported)."""

import tdcr_twin  # noqa: F401  (sets the MUJOCO_GL default)

# No thread counts are set here, nor in the Makefile: a test whose result depends on them sets
# the ones it relies on itself (tests/training/test_scale_out.py sets the learner's torch threads; the
# training workers get theirs from training.factories.worker_thread_vars), so that `make test`,
# plain `pytest` and any OMP_NUM_THREADS in the shell give the same results. OMP_NUM_THREADS=1
# for the whole suite would also hide a thread count changed behind a test's back (TorchRL's
# MultiSyncCollector lowered the learner's: Ray and process workers then parted by 6e-8).
