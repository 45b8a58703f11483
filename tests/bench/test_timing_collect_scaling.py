"""Smoke test of bench/timing/collect_scaling.py: the local collector, 200 frames a phase."""

from bench.timing.collect_scaling import main
from tests.bench.bench_output import rows_after, run_bench


def test_collect_scaling_local(capsys):
    lines = run_bench(main, ["--frames", 200, "--workers", 1, "--backends", "local"], capsys)
    (row,) = rows_after(lines, "collector")
    backend, workers, startup, steps, step_ms, loop_fps, updates = row
    assert (backend, workers) == ("local", "1")
    assert float(steps) > 0 and float(loop_fps) > 0 and float(updates) > 0
    # ms per step per worker is workers / rate (to the printed digits)
    assert abs(float(step_ms) - 1e3 * int(workers) / float(steps)) <= 0.01 + 0.01 * float(step_ms)
    assert "(learner)" in lines[-1]
