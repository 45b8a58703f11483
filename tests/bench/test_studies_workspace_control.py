"""Smoke test of bench/studies/workspace_control.py (``--quick``) for one arm, plant and controller."""

import json

from bench.studies.workspace_control import main
from tests.bench.bench_output import rows_after, run_bench


def test_workspace_control_quick(capsys, tmp_path):
    lines = run_bench(main, ["--quick", "--arms", "default", "--plants", "pcc", "--controllers", "fixed-compliance",
                             "--out", tmp_path], capsys)
    (row,) = rows_after(lines, "arm      plant")[:1]
    assert row[:5] == ["default", "pcc", "fixed-compliance", "6/6", "100%"]  # 3 targets, 2 runs each, all held
    assert row[8] == "0+0"  # no run unstable
    paths = rows_after(lines, "default                    pcc")[:2]
    assert [p[0] for p in paths] == ["ellipse-fast-high", "lissajous-fast-low"]
    assert lines[-2] == f"pictures and results.json in {tmp_path}"
    record = json.loads((tmp_path / "results.json").read_text())
    assert record["config"]["quick"] and (tmp_path / "workspace_default_pcc.png").exists()
