"""The compliance law's baseline search (training/tune_compliance.py): what it searches on,
what it writes after every evaluation, and how its result reaches control.baselines."""

import json

import numpy as np
import pytest

from tdcr_twin.tasks.benchmark import training_paths
from tdcr_twin.control import Gains
from tdcr_twin.robot import preset
from training import tune_compliance as tc


def test_the_gain_vector_round_trips_and_kd_reaches_zero():
    six = np.array([0.5, 1.2, 10.0, 15.0, 0.0, 0.03])
    g = tc.to_gains(tc.to_theta(six))
    np.testing.assert_allclose(g.as_vector(), six[[0, 0, 1, 2, 2, 3, 4, 4, 5]], atol=1e-12)
    assert tc.to_gains(np.full(6, -50.0)).kd.tolist() == [0.0, 0.0, 0.0]  # K_D clipped at zero, never negative
    s = Gains([1, 1, 2], [3, 3, 4], [0, 0, 1]).scaled(1.5)  # the gain margin's scaling
    np.testing.assert_allclose(s.as_vector(), [1.5, 1.5, 3, 4.5, 4.5, 6, 0, 0, 1.5])


def test_training_and_validation_paths_are_other_draws_and_never_the_papers():
    robot = preset("default")
    train = training_paths(robot, np.random.default_rng(0), 2)
    val = training_paths(robot, np.random.default_rng(1), 2)
    from tdcr_twin.tasks.trajectories import eq15, eq17

    t = np.linspace(0, 5, 11)
    for paper in (eq15(), eq17()):  # no training or validation path runs along a paper path
        assert all(np.max(np.linalg.norm(p.position(t) - paper.position(t), axis=1)) > 0.01 for p in train + val)
    assert not np.allclose(train[0].position(t), val[0].position(t))


def test_a_short_search_logs_every_evaluation_and_installs_its_result(tmp_path, monkeypatch):
    """Two Nelder-Mead evaluations and one fuzzy one on the PCC plant: every evaluation in the
    log as it happened, the validation's pick among its candidates, and --install-from
    writing exactly that into the baselines file (here a temporary one)."""
    out = tmp_path / "search"
    assert tc.main(["--plant", "pcc", "--paths", "1", "--val-paths", "1", "--fixed-evals", "2", "--fuzzy-evals", "1",
                    "--start", "0.2,0.2,8,8,0,0", "--no-report", "--out", str(out)]) == 0
    summary = json.loads((out / "compliance_default_pcc.json").read_text())
    stages = [r["stage"] for r in summary["log"]]
    assert stages.count("fixed") >= 2 and stages.count("fuzzy") >= 1
    assert all(np.isfinite(r["cost_m"]) and 0 < r["cost_m"] <= tc.FAILURE_COST_M for r in summary["log"])
    picked = summary["fixed"]
    assert picked["validation_m"] == min(c["validation_m"] for c in picked["validation_candidates"])
    assert picked["gains"] in [c["gains"] for c in picked["validation_candidates"]]
    assert summary["report_only"] == {}  # --no-report; the paper's paths are never in the search's log
    target = tmp_path / "compliance_baselines.json"
    monkeypatch.setattr(tc, "COMPLIANCE_FILE", target)
    assert tc.main(["--install-from", str(out / "compliance_default_pcc.json")]) == 0
    entry = json.loads(target.read_text())["default"]["pcc"]
    # four significant digits, and a K_D that the log-coordinates left at 1e-18 or so installed as 0
    np.testing.assert_allclose(entry["fixed"], picked["gains"], rtol=1e-3, atol=1e-9)
    assert all(v == 0.0 or abs(v) >= 1e-9 for v in entry["fixed"])
    assert entry["provenance"]["training_paths"] == summary["training_paths"]
    assert "tune_compliance.py" in entry["provenance"]["command"]


def test_bad_arguments_and_an_unfinished_search_are_refused(tmp_path, capsys):
    for argv, message in ((["--plant", "pcc", "--start", "1,2"], "--start needs six gains"),
                          (["--plant", "pcc", "--start", "1,1,1,1,0,x"], "--start needs six gains"),
                          (["--plant", "pcc", "--paths", "0"], "--paths must be >= 1"),
                          ([], "--plant pcc|twin is needed")):
        with pytest.raises(SystemExit) as exc:
            tc.main(argv)
        assert exc.value.code == 2 and message in capsys.readouterr().err
    partial = tmp_path / "partial.json"
    partial.write_text(json.dumps({"command": "x", "robot": "default", "plant": "pcc", "log": []}))
    with pytest.raises(SystemExit) as exc:
        tc.main(["--install-from", str(partial)])
    assert exc.value.code == 2 and "not finished" in capsys.readouterr().err
