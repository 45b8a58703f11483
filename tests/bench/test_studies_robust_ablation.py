"""Smoke test of bench/studies/robust_ablation.py (``--quick``: `default`, 2 twins each side):
one row per part and condition, and each switched-off part really off (the overrides reach the
controller): without the tip prediction the 100 ms camera costs the path, with it not."""

from bench.studies.robust_ablation import PARTS, main, parts_for, table_markdown
from tests.bench.bench_output import rows_after, run_bench


def test_robust_ablation_quick(capsys):
    lines = run_bench(main, ["--quick", "--workers", 1], capsys)
    rows = rows_after(lines, "path  robot")
    mm = {}
    for r in rows:
        # path, robot, part (1-3 words), condition (1-3 words), mean, worst, tracked
        words = r[2:-3]
        part = next(p for p in PARTS if " ".join(words).startswith(p + " ") or " ".join(words) == p)
        mm[(part, " ".join(words)[len(part) + 1:])] = float(r[-3].removesuffix("mm"))
    parts = parts_for("default")
    assert {p for p, _ in mm} == set(parts) and len(mm) == len(parts) * 6  # nominal, 100 ms, 150 ms, USB, in, out
    assert "no tip lead" not in parts and "no tip lead" in parts_for("long")  # `default` runs without a lead
    for part in ("no reference preview", "50 ms period", "no friction compensation", "no friction adaptation"):
        assert part in parts  # both arms' twin baselines: 10 ms, a preview, the compensation adapting
    assert set(parts_for("long")) == set(PARTS)
    assert mm[("installed", "delay 100 ms")] < 1.5 * mm[("installed", "nominal")]
    assert mm[("no tip prediction", "delay 100 ms")] > 3 * mm[("installed", "delay 100 ms")]


def test_table_markdown_marks_runs_that_did_not_track():
    s = {"mean_mm": 2.0, "worst_mm": 3.0, "tracked": 19, "n": 20}
    one = {"mean_mm": 1.0, "worst_mm": 1.0, "tracked": 1, "n": 1}
    md = table_markdown({"long": {"installed": {"nominal": one, "inside": s}}})
    assert "| eq17, `long` | installed | 1.0 | 2.0 / 3.0 (1/20 not tracked) |" in md
    assert md.splitlines()[0] == "| path, arm | law | nominal | inside |"
