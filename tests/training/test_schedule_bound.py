"""The direct policy search that bounds DRL-MTJ (training/schedule_bound.py): the network's
parameter layout, its start at the baseline, and a tiny search end to end."""

import json

import numpy as np
import pytest

from tdcr_twin.control import ScaledGains
from tdcr_twin.control.baselines import compliance_gains
from tdcr_twin.control.drl import DRLGainTuner
from tdcr_twin.envs.gain_tuning import MTJGainTuningEnv
from training.schedule_bound import ActorShape, main


def test_flat_parameters_round_trip_into_the_actors_layers():
    shape = ActorShape(12)
    assert [w.shape for w, _ in shape.weights(np.zeros(shape.size))] == [(36, 12), (36, 36), (36, 36), (9, 36)]
    x = np.arange(shape.size, dtype=float)
    back = np.concatenate([np.r_[W.ravel(), b] for W, b in shape.weights(x)])
    assert np.array_equal(back, x)
    with pytest.raises(ValueError, match="parameters"):
        shape.weights(np.zeros(shape.size - 1))


def test_the_search_starts_at_the_plants_baseline_gains():
    env = MTJGainTuningEnv("default", "pcc", law="compliance", action_map="log_residual", observation="scaled")
    shape = ActorShape(12)
    x0 = shape.initial(np.random.default_rng(0))
    tuner = DRLGainTuner(shape.weights(x0), env.actor_config())
    rng = np.random.default_rng(1)
    for _ in range(5):
        state = np.r_[rng.normal(0, 0.1, 3), rng.normal(0, 0.01, 3), rng.uniform(1, 40, 6)]
        assert np.allclose(tuner.gains(state).as_vector(), compliance_gains("default", "pcc").as_vector())


def test_tiny_search_writes_its_record_and_actor(tmp_path, capsys):
    assert main(["--plant", "pcc", "--paths", "1", "--val-paths", "1", "--evals", "4", "--popsize", "4",
                 "--window-s", "2", "--val-every", "1", "--fixed-only", "--out", str(tmp_path)]) == 0
    rec = json.loads((tmp_path / "bound_default_pcc_fixed_installed.json").read_text())
    assert rec["evals"] == 4 and len(rec["generations"]) == 1
    assert rec["baseline"]["start_validation_m"] == pytest.approx(rec["baseline"]["validation_m"])
    assert rec["baseline"]["start_training_m"] == pytest.approx(rec["baseline"]["training_m"])
    # the result is the better of the start and the validated candidates: never worse than the baseline
    assert rec["best"]["validation_m"] == min(rec["baseline"]["validation_m"], rec["generations"][0]["validation_m"])
    tuner = DRLGainTuner.load(tmp_path / "bound_default_pcc_fixed_installed.npz")
    assert tuner.law == "compliance" and tuner.config["plant"] == "pcc"
    assert rec["family"] == "nominal" and rec["law_params"] == "installed" and "mtj_params" in tuner.config
    assert "val gain" in capsys.readouterr().out


def test_summary_counts_the_start_as_a_candidate(tmp_path):
    from training.schedule_bound import summary

    rec = {"robot": "default", "plant": "pcc", "evals": 20, "fixed_only": True, "start_from": None,
           "baseline": {"validation_m": 0.002, "start_validation_m": 0.002},
           "generations": [{"t_s": 12.0}], "best": {"validation_m": 0.003}}  # no candidate beat the start
    (tmp_path / "bound_default_pcc_fixed.json").write_text(json.dumps(rec))
    line = summary(tmp_path)[2]
    assert "output biases" in line and "| 2.00 mm | 2.00 mm | 2.00 mm | +0 % |" in line


def test_margin_search_selects_on_the_baselines_margin_cost_and_keeps_the_nominal_one(tmp_path):
    from training.schedule_bound import summary

    assert main(["--plant", "pcc", "--paths", "1", "--val-paths", "1", "--evals", "2", "--popsize", "2",
                 "--window-s", "2", "--val-every", "1", "--fixed-only", "--margin", "--out", str(tmp_path)]) == 0
    rec = json.loads((tmp_path / "bound_default_pcc_fixed_margin_installed.json").read_text())
    b = rec["baseline"]
    assert rec["margin"] and b["start_validation_m"] == pytest.approx(b["validation_m"])
    # the search's cost is the baselines' own: tune_compliance.candidate_cost of the baseline gains
    from tdcr_twin.tasks.benchmark import training_paths
    from tdcr_twin.control import FixedGains
    from tdcr_twin.control.baselines import compliance_params
    from tdcr_twin.robot import load
    from training.tune_compliance import PlantSet, candidate_cost, set_cost

    robot, fixed = load("default"), FixedGains(compliance_gains("default", "pcc"))
    val = training_paths(robot, np.random.default_rng(1), 1)
    assert b["validation_m"] == pytest.approx(
        candidate_cost(robot, compliance_params(), lambda k: ScaledGains(fixed, k), PlantSet(robot, "pcc", 1, 1), val))
    assert b["validation_nominal_m"] == pytest.approx(
        set_cost(robot, compliance_params(), lambda k: fixed, PlantSet(robot, "pcc", 1, 1), val))
    assert rec["best"]["validation_m"] >= rec["best"]["validation_nominal_m"]
    line = summary(tmp_path)[2]
    assert "with gain margin" in line and f"{b['validation_nominal_m'] * 1e3:.2f} -> " in line


def test_resume_refuses_a_search_saved_with_other_options(tmp_path, capsys):
    import shutil

    tiny = ["--plant", "pcc", "--paths", "1", "--val-paths", "1", "--popsize", "2", "--window-s", "1",
            "--val-every", "1", "--out", str(tmp_path)]
    assert main(tiny + ["--fixed-only", "--evals", "2"]) == 0
    first, other = tmp_path / "bound_default_pcc_fixed_installed.npz", tmp_path / "other.npz"
    shutil.copy(first, other)
    assert main(tiny + ["--start-from", str(first), "--evals", "2"]) == 0  # bound_default_pcc_from_fixed.*
    capsys.readouterr()
    with pytest.raises(SystemExit):  # the same file name, another start: not the search that was saved
        main(tiny + ["--start-from", str(other), "--evals", "4", "--resume"])
    assert "was run with other start_from" in capsys.readouterr().err


def test_the_robust_family_needs_the_twin(capsys):
    for argv in (["--plant", "pcc", "--family", "robust"], ["--plant", "twin", "--twins", "-1"]):
        with pytest.raises(SystemExit):
            main(argv)
        assert "--family robust needs --plant twin" in capsys.readouterr().err
