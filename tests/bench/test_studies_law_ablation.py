"""Smoke test of bench/studies/law_ablation.py (``--quick``): one target, two fast paths."""

from bench.studies.law_ablation import main
from tests.bench.bench_output import run_bench


def test_law_ablation_quick(capsys):
    lines = run_bench(main, ["--arms", "default", "--plants", "pcc", "--targets", 1, "--path-seeds", 5, "--quick"],
                      capsys)
    start = next(i for i, ln in enumerate(lines) if ln.startswith("arm"))
    rows = {ln[15:27].strip(): ln[28:].split() for ln in lines[start + 1:start + 4]}  # arm<8, plant<5, variant<12
    assert set(rows) == {"law", "no governor", "no leak"}
    assert rows["law"][:2] == ["2/2", "2/2"]  # holds and paths tracked
    peak = {k: float(r[-2]) for k, r in rows.items() if k != "no governor"}  # the largest peak tension [N]
    assert peak["law"] <= peak["no leak"]  # what the null-space leak is for
