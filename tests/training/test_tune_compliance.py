"""The compliance law's baseline search (training/tune_compliance.py): what it searches on,
what it writes after every evaluation, and how its result reaches control.baselines."""

import json

from dataclasses import replace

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
                    "--start", "0.2,0.2,8,8,0,0", "--no-report", "--period", "0.025", "--preview", "0.025",
                    "--out", str(out)]) == 0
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
    assert entry["params"] == {"dt_s": 0.025, "reference_preview_s": 0.025}  # the period and preview it ran at


def test_a_candidate_costs_the_same_in_two_worker_processes_as_in_this_one():
    """share(task, 2): the runs go to forked workers that inherit the plants and paths; each
    run builds its plant afresh, so the costs are identical to the serial ones."""
    from tdcr_twin.control import FixedGains
    from tdcr_twin.control.baselines import compliance_gains, compliance_params

    robot = preset("default")
    params = compliance_params()
    task = tc.Task(robot, params, tc.PlantSet(robot, "pcc", 0, 0), tc.training_paths(robot, np.random.default_rng(0), 3),
                   tc.PlantSet(robot, "pcc", 0, 1), tc.training_paths(robot, np.random.default_rng(1), 1))
    g = compliance_gains("default", "pcc")
    costs = []
    try:
        for workers in (2, 1):
            tc.share(task, workers)
            costs.append((tc.candidate_cost(robot, params, lambda k: FixedGains(g.scaled(k)), task.plants, task.train),
                          tc.set_cost(robot, params, lambda k: FixedGains(g.scaled(k)), task.val_plants, task.val)))
    finally:
        tc.share(task, 1)
    assert costs[0] == costs[1] and all(0 < c < tc.FAILURE_COST_M for c in costs[0])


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


def test_the_robust_family_spans_cameras_and_the_training_ranges_corners_with_its_own_draws(monkeypatch):
    robot = preset("default")
    fam = tc.robust_family(robot, 2, seed=0)
    names = [v.name for v in fam]
    assert names[0] == "nominal" and fam[0].camera is None and not fam[0].twin_parameters  # the margin's plant
    latencies = [v.camera.latency_s for v in fam if v.camera is not None]
    assert max(latencies) >= 0.15 and any(0 < lat < 0.15 for lat in latencies)
    damping = [v.twin_parameters.get("damping_scale", 1.0) for v in fam]
    assert min(damping) == 0.5 and max(damping) == 2.0  # the corners of configs/randomization.toml
    twins = [v for v in fam if v.name.startswith("twin ")]
    assert len(twins) == 2 and twins[0].twin_parameters != twins[1].twin_parameters
    other = tc.robust_family(robot, 2, seed=1)  # the validation family: other draws
    assert other[3].twin_parameters["damping_scale"] != twins[0].twin_parameters["damping_scale"]
    costs = [0.001, 0.003, 0.002]

    class Fixed(tc.PlantSet):  # the robust cost: (1 - w) mean + w worst
        def __init__(self):
            self.family = "robust"

        def __len__(self):
            return len(costs)

        def make(self, i, dt_s):
            return costs[i]

    from tdcr_twin.control.baselines import compliance_params

    monkeypatch.setattr(tc, "run_outcome", lambda robot, params, tuner, plant, traj: (plant, True))
    got = tc.set_cost(robot, compliance_params(), lambda k: None, Fixed(), [None])
    assert got == pytest.approx((1 - tc.WORST_WEIGHT) * np.mean(costs) + tc.WORST_WEIGHT * max(costs))


def test_the_law_coordinates_round_trip_and_the_damping_reaches_zero():
    from tdcr_twin.control.baselines import compliance_params

    p = compliance_params()
    assert tc.law_params(np.zeros(6)) == {}  # six coordinates: the gains only
    theta = np.append(np.zeros(6), np.log(250.0 + tc.DAMPING_OFFSET_N_S_M))
    assert tc.law_params(theta) == {"tendon_damping_n_s_m": pytest.approx(250.0)}
    assert tc.law_params(np.append(np.zeros(6), -50.0))["tendon_damping_n_s_m"] == 0.0
    both = tc.law_params(np.append(theta, np.log(0.07)))
    assert both == {"tendon_damping_n_s_m": pytest.approx(250.0), "velocity_filter_s": pytest.approx(0.07)}
    replace(p, **both)  # valid MTJParams
    entry = tc.entry_of({"command": "c", "training_paths": [], "validation_paths": [], "twins": 8, "family": "robust",
                         "fixed": {"gains": [1] * 9, "tendon_damping_n_s_m": 123.456, "velocity_filter_s": 0.0712345,
                                   "validation_m": 0.01},
                         "fuzzy": {"ranges": {"kp": [[1] * 3, [2] * 3]}, "e_scale_m": 0.01, "edot_scale_m_s": 0.05,
                                   "validation_m": 0.01}})
    assert entry["params"] == {"tendon_damping_n_s_m": 123.5, "velocity_filter_s": 0.07123}
    assert entry["provenance"]["family"] == "robust"


def test_a_hold_that_never_settled_costs_its_distance_on_top_of_the_rmse(monkeypatch):
    class Result:
        def __init__(self, converged, error, problems=()):
            self.metrics = {"rmse_m": {"norm": 0.002}, "problems": dict.fromkeys(problems, ""),
                            "preroll_converged": converged, "preroll_error_m": error}

    from tdcr_twin.control.baselines import compliance_params

    robot, params = preset("default"), compliance_params()
    for result, cost in ((Result(True, 0.0005), 0.002), (Result(False, 0.004, ["preroll_timed_out"]), 0.006),
                         (Result(False, 0.5, ["preroll_timed_out"]), tc.FAILURE_COST_M),
                         (Result(True, 0.0, ["diverged"]), tc.FAILURE_COST_M)):
        monkeypatch.setattr(tc, "track", lambda *a, r=result, **k: r)
        assert tc.run_cost(robot, params, None, None, None) == pytest.approx(cost)


def test_the_lead_stage_picks_the_validation_s_best_and_its_entry_carries_it(tmp_path, monkeypatch, capsys):
    for argv, message in ((["--plant", "twin", "--family", "robust", "--start-installed", "--leads", "0,0.2"],
                           "--leads needs leads in [0, 0.05]"),
                          (["--plant", "twin", "--family", "robust", "--start-installed", "--period", "0.01",
                            "--leads", "0,0.025"], "--leads needs leads in [0, 0.01]"),
                          (["--plant", "twin", "--period", "0.0001"], "--period must be"),
                          (["--plant", "twin", "--preview", "-0.1"], "--preview must be"),
                          (["--plant", "twin", "--highpass", "0"], "--highpass must be"),
                          (["--plant", "twin", "--friction-comp", "-1"], "--friction-comp must be"),
                          (["--plant", "twin", "--family", "robust", "--start-installed", "--friction-comps", "1,x"],
                           "--friction-comps needs tensions"),
                          (["--plant", "twin", "--friction-comps", "1"], "--family robust"),
                          (["--plant", "twin", "--family", "robust", "--start-installed", "--choose-only"],
                           "--choose-only needs"),
                          (["--plant", "twin", "--workers", "0"], "--workers must be"),
                          (["--plant", "twin", "--family", "robust", "--leads", "0,0.025"], "needs --start"),
                          (["--plant", "pcc", "--start-installed", "--leads", "0.025"], "--family robust")):
        with pytest.raises(SystemExit) as exc:
            tc.main(argv)
        assert exc.value.code == 2 and message in capsys.readouterr().err
    seen = []

    def fake_outcome(robot, params, make_tuner, plants, paths):  # lowest cost at 0.025, fewest unsettled at 0.05
        seen.append((params.tip_lead_s, plants, paths))
        return abs(params.tip_lead_s - 0.025) + 0.01, int(params.tip_lead_s < 0.05)

    monkeypatch.setattr(tc, "set_outcome", fake_outcome)
    from tdcr_twin.control.baselines import compliance_params

    task = tc.Task(preset("default"), compliance_params(), "train plants", ["train"], "val plants", ["val"])
    search = tc.Search(tmp_path / "s.json", {})
    start = np.array([1.0, 1.0, 10.0, 10.0, 0.1, 0.1])
    assert tc.choose(search, task, start, "lead", [0.0, 0.025, 0.05]) == 0.05  # the verdict first
    assert tc.choose(search, task, start, "lead", [0.0, 0.025, 0.04]) == 0.025  # then the cost
    assert all(plants == "val plants" and paths == ["val"] for _, plants, paths in seen)  # validation only
    saved = json.loads((tmp_path / "s.json").read_text())["lead"]
    assert saved["chosen_s"] == 0.025 and saved["unsettled"] == [1, 1, 1]
    entry = tc.entry_of({"command": "c", "training_paths": [], "validation_paths": [], "twins": 8, "family": "robust",
                         "fixed": {"gains": [1] * 9, "tendon_damping_n_s_m": 100.0, "tip_lead_s": 0.025,
                                   "validation_m": 0.01},
                         "fuzzy": {"ranges": {"kp": [[1] * 3, [2] * 3]}, "e_scale_m": 0.01, "edot_scale_m_s": 0.05,
                                   "validation_m": 0.01}})
    assert entry["params"] == {"tendon_damping_n_s_m": 100.0, "tip_lead_s": 0.025}
    replace(compliance_params(), **entry["params"])  # valid MTJParams


def test_choose_only_writes_the_installed_entry_back_with_the_validation_family_s_choice(tmp_path, monkeypatch):
    """--choose-only: stage 0 at the installed law, on the validation family only; the entry
    keeps its gains and fuzzy tuner, its params get the chosen friction compensation and its
    provenance the choice (a zero choice removes the parameter)."""
    table = {"long": {"twin": {"fixed": [1.0] * 9, "params": {"dt_s": 0.01, "friction_compensation_n": 0.5},
                               "fuzzy": {"e_scale_m": 0.005}, "provenance": {"command": "the search"}}}}
    file = tmp_path / "compliance_baselines.json"
    file.write_text(json.dumps(table))
    monkeypatch.setattr(tc, "COMPLIANCE_FILE", file)
    seen = []

    def fake_outcome(robot, params, make_tuner, plants, paths):  # lowest at 1 N, every pre-roll settled
        seen.append((params.friction_compensation_n, params.dt_s, plants.seed))
        return abs(params.friction_compensation_n - 1.0) + 0.01, 0

    monkeypatch.setattr(tc, "set_outcome", fake_outcome)
    monkeypatch.setattr(tc, "share", lambda task, workers: None)
    argv = ["--robot", "long", "--plant", "twin", "--family", "robust", "--start-installed", "--twins", "1",
            "--paths", "1", "--val-paths", "1", "--seed", "3", "--friction-comps", "0,1,1.5", "--choose-only",
            "--install", "--out", str(tmp_path / "run")]
    assert tc.main(argv) == 0
    assert [v for v, _, _ in seen] == [0.0, 1.0, 1.5]
    assert all(seed == 4 for _, _, seed in seen)  # the validation family (seed + 1)
    from tdcr_twin.control.baselines import compliance_tuned_params
    assert all(dt == compliance_tuned_params("long", "twin")["dt_s"] for _, dt, _ in seen)  # the installed law's
    entry = json.loads(file.read_text())["long"]["twin"]
    assert entry["fixed"] == [1.0] * 9 and entry["fuzzy"] == {"e_scale_m": 0.005}
    assert entry["params"] == {"dt_s": 0.01, "friction_compensation_n": 1.0}
    chosen = entry["provenance"]["chosen"]
    assert chosen["friction_compensation"]["chosen_n"] == 1.0 and "--choose-only" in chosen["command"]
    assert entry["provenance"]["command"] == "the search"
    off = tc.chosen_entry(entry, {"command": "c", "validation_paths": [],
                                  "friction_compensation": {"choices_n": [0.0], "validation_m": [0.1], "chosen_n": 0.0}})
    assert "friction_compensation_n" not in off["params"]


def test_friction_adapt_is_set_on_the_installed_law_before_the_choice_and_carried_by_the_entry(tmp_path, monkeypatch):
    """--friction-adapt with --choose-only: every validation run of stage 0 has that adaptation,
    the entry written back carries it beside the choice; a zero removes it; a bad rate is refused."""
    table = {"long": {"twin": {"fixed": [1.0] * 9, "params": {"dt_s": 0.01, "friction_compensation_n": 0.5},
                               "provenance": {"command": "the search"}}}}
    file = tmp_path / "compliance_baselines.json"
    file.write_text(json.dumps(table))
    monkeypatch.setattr(tc, "COMPLIANCE_FILE", file)
    seen = []

    def fake_outcome(robot, params, make_tuner, plants, paths):
        seen.append(params.friction_adaptation_n_m_s)
        return abs(params.friction_compensation_n - 0.75) + 0.01, 0

    monkeypatch.setattr(tc, "set_outcome", fake_outcome)
    monkeypatch.setattr(tc, "share", lambda task, workers: None)
    argv = ["--robot", "long", "--plant", "twin", "--family", "robust", "--start-installed", "--twins", "1",
            "--paths", "1", "--val-paths", "1", "--friction-comps", "0.5,0.75", "--friction-adapt", "100",
            "--choose-only", "--install", "--out", str(tmp_path / "run")]
    assert tc.main(argv) == 0
    assert seen == [100.0, 100.0]
    entry = json.loads(file.read_text())["long"]["twin"]
    assert entry["params"] == {"dt_s": 0.01, "friction_compensation_n": 0.75, "friction_adaptation_n_m_s": 100.0}
    assert entry["provenance"]["chosen"]["set"] == {"friction_adaptation_n_m_s": 100.0}
    again = tc.chosen_entry(entry, {"command": "c2", "validation_paths": [],
                                    "friction_compensation": {"choices_n": [1.0], "validation_m": [0.1], "chosen_n": 1.0}})
    assert again["provenance"]["chosen"]["before"]["command"] == entry["provenance"]["chosen"]["command"]
    summary = {"command": "c", "validation_paths": [],
               "friction_compensation": {"choices_n": [0.75], "validation_m": [0.1], "chosen_n": 0.75}}
    assert "friction_adaptation_n_m_s" not in tc.chosen_entry(entry, summary, {"friction_adaptation_n_m_s": 0.0})["params"]
    for bad in ("-1", "nan", "1e5"):
        with pytest.raises(SystemExit):
            tc.parse_args(argv[:-6] + ["--friction-adapt", bad])
