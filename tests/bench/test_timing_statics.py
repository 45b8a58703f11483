"""Smoke test of bench/timing/statics.py (``--quick``): the tables, the README's table, and
the PCC model against the closed-form arc, which the quick run computes in full."""

from bench.timing.statics import main
from tests.bench.bench_output import markdown_column, rows_after, run_bench, saved, saved_markdown


def test_statics_quick(capsys, tmp_path):
    lines = run_bench(main, ["--quick", "--save", tmp_path], capsys)
    solves = rows_after(lines, "robot")[:2]
    assert [r[0] for r in solves] == ["default", "rao2021"]
    assert all(float(r[-1]) < 1e-9 for r in solves)  # moment residual at convergence [N m]
    arc = {float(r[0]): r for r in rows_after(lines, "bend [rad]")}
    assert len(arc) == 7
    # The README's figures: 0.37 mm at 1 rad, 2.7 mm at 2 rad, on both arms (same segment length).
    assert arc[1.0][2] == arc[1.0][4] == "0.3661" and arc[2.0][2] == "2.7340"
    table = saved_markdown(tmp_path, "statics")
    assert markdown_column(table) == markdown_column(saved("statics"))  # the quantities the README shows
