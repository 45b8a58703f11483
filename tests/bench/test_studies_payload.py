"""Smoke test of bench/studies/payload.py (one controller on `default`) and its recovery time
on signals whose answer is known."""

import numpy as np

from bench.studies.payload import RECOVER_HOLD_S, RECOVER_M, main, recovery_s
from tests.bench.bench_output import rows_after, run_bench


def test_recovery_is_the_first_lasting_return_within_the_band():
    t = np.arange(0, 10, 0.01)
    d = np.where(t < 2.0, 0.0, 5e-3 * np.exp(-(t - 2.0) / 0.5))  # 5 mm more error at 2 s, decaying in 0.5 s
    expected = 0.5 * np.log(5e-3 / RECOVER_M)  # below the band from then on
    assert abs(recovery_s(t, d, 2.0) - expected) < 0.011
    # out of the band again before the hold was long enough: it counts from after that
    bounce = d + np.where((t > 2.9) & (t < 3.0), 2 * RECOVER_M, 0.0)
    assert abs(recovery_s(t, bounce, 2.0) - 1.0) < 0.011
    assert recovery_s(t, np.full_like(t, 2 * RECOVER_M), 2.0) == float("inf")
    late = np.where(t < 9.7, 2 * RECOVER_M, 0.0)  # within the band only for the last 0.3 s: not held
    assert RECOVER_HOLD_S > 0.3 and recovery_s(t, late, 2.0) == float("inf")


def test_payload_quick(capsys):
    peaks = {}
    for grams in (20, 80):
        lines = run_bench(main, ["--arms", "default", "--controllers", "fixed", "--workers", 1, "--mass-g", grams],
                          capsys)
        path, hold = rows_after(lines, "run   robot")
        assert path[:3] == ["eq15", "default", "fixed"] and hold[:3] == ["hold", "default", "fixed"]
        peaks[grams] = float(hold[5].removesuffix("mm"))
        assert float(path[3].removesuffix("mm")) > 0 and float(hold[3].removesuffix("mm")) < 1.0  # a hold is held
    assert 0 < peaks[20] < peaks[80]  # a heavier load sags the tip further
