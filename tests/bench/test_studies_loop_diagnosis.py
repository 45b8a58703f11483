"""Smoke test of bench/studies/loop_diagnosis.py without the twin: two bends, two targets."""

import json

from bench.studies.loop_diagnosis import main
from tests.bench.bench_output import run_bench


def test_loop_diagnosis_pcc_only(capsys, tmp_path):
    lines = run_bench(main, ["--no-twin", "--targets", 2, "--bends", 2, "--out", tmp_path], capsys)
    sweep = [ln.split() for ln in lines if ln[:8].strip() in ("default", "long") and ln[9:14].strip() in ("same", "S")]
    assert len(sweep) == 8
    record = json.loads((tmp_path / "ablation.json").read_text())
    assert (tmp_path / "compliance.png").stat().st_size > 0
    for arm in ("default", "long"):
        a = record["ablation"][arm]
        assert list(a) == ["paper", "tendon integral", "normalized", "compliance law"]
        # The compliance law holds every target the paper's law does not (docs/workspace_control.md).
        assert a["compliance law"]["held"] == a["compliance law"]["n"] == 2
        assert a["compliance law"]["ran_away"] == 0
