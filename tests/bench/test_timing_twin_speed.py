"""Smoke test of bench/timing/twin_speed.py (``--quick``): the real-time factor, the study's
rows, rendering, and the README's table."""

from bench.timing.twin_speed import main
from tests.bench.bench_output import markdown_column, rows_after, run_bench, saved, saved_markdown


def test_twin_speed_quick(capsys, tmp_path):
    lines = run_bench(main, ["--quick", "--save", tmp_path], capsys)
    assert lines[0].startswith("default twin: 2 links per subsegment")
    study = rows_after(lines, "links")
    assert [(r[0], r[1]) for r in study] == [("2", "12.5"), ("2", "25.0")]
    assert study[0][-2:] == ["<-", "default"] and len(study[1]) == 6  # the default is marked
    # Implicit integration is first-order in time: the trajectory error grows with the step.
    assert float(study[0][4]) < float(study[1][4])
    assert sum(ln.startswith("rendering 640x480") for ln in lines) == 3
    table = saved_markdown(tmp_path, "twin_speed")
    assert markdown_column(table) == markdown_column(saved("twin_speed"))
