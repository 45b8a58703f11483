"""The tuned baselines and their training path: what the search relies on, and what the
demo and the bench use."""

import numpy as np
import pytest

from tdcr_twin.control import FixedGains, FuzzyGainTuner, Gains, MTJController
from tdcr_twin.control.baselines import BASELINES, baseline_params, make_controller, make_tuner
from tdcr_twin.tasks.evaluation import run_tracking
from tdcr_twin.tasks.plants import PCCPlant, TwinPlant
from tdcr_twin.robot import preset
from tdcr_twin.pcc.statics import PCCStatics
from tdcr_twin.tasks.trajectories import check_reachable, eq15, random_moves


def test_random_moves_are_seeded_start_straight_and_stay_reachable():
    robot = preset("default")
    a = random_moves(robot, np.random.default_rng(0), 4)
    b = random_moves(robot, np.random.default_rng(0), 4)
    c = random_moves(robot, np.random.default_rng(1), 4)
    t = np.linspace(0, a.duration_s, 97)
    np.testing.assert_array_equal(a.position(t), b.position(t))
    assert not np.allclose(a.position(t), c.position(t))
    np.testing.assert_allclose(a.position([0.0])[0], [0, 0, robot.total_length_m], atol=1e-12)
    assert a.duration_s == pytest.approx(4 * (1.5 + 0.5))
    # Every target is the tip of a one-plane bend, so the PCC statics reaches it.
    check_reachable(a, PCCStatics(robot), max_tension_n=robot.tendons.working_limit_n, samples=5)
    with pytest.raises(ValueError, match="n_moves must be an integer >= 1"):
        random_moves(robot, np.random.default_rng(0), 0)


def test_random_move_targets_are_gentle_bends_of_the_arm():
    """Targets (the dwell points) are inside the arm's reach, upright (bends of at most 0.8
    rad per segment), and each move is longer than 5 cm."""
    robot = preset("default")
    traj = random_moves(robot, np.random.default_rng(2), 6)
    ends = traj.position(np.arange(1, 7) * 2.0 - 0.5)  # during each dwell: the targets
    assert np.all(np.linalg.norm(ends, axis=1) < robot.total_length_m)
    assert np.all(ends[:, 2] > 0.2)
    assert np.all(np.linalg.norm(np.diff(ends, axis=0), axis=1) > 0.05)


# A C-bend of each arm, about 0.15 m off its axis (on `long`, next to the eq. 17 circle).
TARGET_TENSIONS = {"default": [0, 0, 12, 6, 0, 0], "long": [0, 0, 6, 3, 0, 0]}


@pytest.mark.parametrize("robot_name", ["default", "long"])
@pytest.mark.parametrize("name", ["fixed", "fuzzy"])
def test_tuned_baselines_hold_a_static_target(name, robot_name):
    """The tuned baselines as the issue asks of the loop: a reachable target within 1 mm on the
    PCC plant and within 2 mm on the twin, 10 s after starting from the straight arm."""
    robot = preset(robot_name)
    target = PCCStatics(robot).solve(TARGET_TENSIONS[robot_name]).tip_m
    for plant, tol in ((PCCPlant(robot), 1e-3), (TwinPlant(robot), 2e-3)):
        ctl, tuner = MTJController(robot, baseline_params()), make_tuner(name, robot_name)
        m = plant.reset()
        for _ in range(200):
            e = target - m.tip_m
            g = tuner.gains(np.concatenate([m.tip_m, e, m.tensions_n]), -ctl.velocity)
            T = ctl.step(m.tip_m, m.tendon_lengths_m, target, np.zeros(3), g)
            assert np.all(T >= ctl.slack.floor_n) and np.all(T <= robot.tendons.working_limit_n)
            m = plant.apply(T)
        assert np.linalg.norm(plant.true_tip_m - target) < tol, (name, type(plant).__name__)


def test_make_tuner_builds_the_tuned_baselines_and_refuses_the_rest():
    assert isinstance(make_tuner("fuzzy"), FuzzyGainTuner)
    fixed = make_tuner("fixed")
    assert isinstance(fixed, FixedGains)
    np.testing.assert_array_equal(fixed.gains(np.zeros(12), np.zeros(3)).as_vector(), BASELINES["default"]["fixed"])
    long = make_tuner("fixed", "long").gains(np.zeros(12), np.zeros(3)).as_vector()
    np.testing.assert_array_equal(long, BASELINES["long"]["fixed"])
    own = Gains([1, 1, 1], [2, 2, 2], [0, 0, 0])
    assert make_tuner("fixed", gains=own).gains(np.zeros(12), np.zeros(3)) is own
    with pytest.raises(ValueError, match="explicit gains apply to the fixed controller only"):
        make_tuner("fuzzy", gains=own)
    with pytest.raises(ValueError, match=r"unknown MTJ controller 'pid'; available: \['fixed', 'fuzzy', 'drl'\]"):
        make_tuner("pid")
    assert baseline_params().use_h is False and baseline_params(use_h=True).use_h is True


def test_a_robot_without_tuned_baselines_gets_the_default_arms_with_a_note(capsys):
    g = make_tuner("fixed", "my-arm").gains(np.zeros(12), np.zeros(3)).as_vector()
    np.testing.assert_array_equal(g, BASELINES["default"]["fixed"])
    assert "no tuned baseline for robot 'my-arm'" in capsys.readouterr().err


def test_a_robot_identified_from_an_arm_gets_that_arms_baselines_with_a_note(capsys):
    """tdcr-twin identify names its robot ARM_identified (sim2real.identify.identified_name):
    every table (compliance law per plant, paper law, shipped actors) gives it ARM's entry;
    an identified robot of an untuned arm still gets the default arm's."""
    from tdcr_twin.control.baselines import (COMPLIANCE_BASELINES, POLICIES, baseline_arm, compliance_fuzzy,
                                             compliance_gains, shipped_policy)

    assert baseline_arm("long_identified", COMPLIANCE_BASELINES) == "long"
    assert baseline_arm("long_identified_identified", BASELINES) == "long"
    assert baseline_arm("long", BASELINES) == "long"
    assert baseline_arm("my-arm_identified", BASELINES) is None and baseline_arm("_identified", BASELINES) is None
    for plant in ("pcc", "twin"):
        np.testing.assert_array_equal(compliance_gains("long_identified", plant).as_vector(),
                                      COMPLIANCE_BASELINES["long"][plant]["fixed"])
        mine, long = compliance_fuzzy("long_identified", plant), compliance_fuzzy("long", plant)
        for k in ("kp", "ki", "kd"):
            np.testing.assert_array_equal(mine.high[k], long.high[k])
    err = capsys.readouterr().err
    assert err.count("note: robot 'long_identified' was identified from 'long' (tdcr-twin identify): using the "
                     "'long' arm's compliance-law baseline on the") == 4 and "default arm" not in err
    paper = make_tuner("fixed", "long_identified").gains(np.zeros(12), np.zeros(3)).as_vector()
    np.testing.assert_array_equal(paper, BASELINES["long"]["fixed"])
    assert not np.array_equal(paper, BASELINES["default"]["fixed"])
    assert "using the 'long' arm's paper-law baselines" in capsys.readouterr().err
    assert shipped_policy("long_identified", "twin") == POLICIES / "drl_mtj_long.npz"
    np.testing.assert_array_equal(compliance_gains("my-arm_identified", "twin").as_vector(),
                                  COMPLIANCE_BASELINES["default"]["twin"]["fixed"])
    assert "no compliance-law baseline for robot 'my-arm_identified' on the twin plant; using the default" in (
        capsys.readouterr().err)


def test_run_tracking_writes_its_files_and_matches_track(tmp_path):
    from tdcr_twin.tasks.evaluation import track

    robot = preset("default")
    run = run_tracking(robot, make_tuner("fixed"), "pcc", eq15(), tmp_path, label="fixed MTJ", duration_s=1.0,
                       progress=False)
    assert {"csv", "png", "md"} <= set(run["files"]) and all(p.exists() for p in run["files"].values())
    again = track(MTJController(robot, baseline_params()), make_tuner("fixed"), PCCPlant(robot), eq15(),
                  duration_s=1.0)
    np.testing.assert_array_equal(run["result"].tip_m, again.tip_m)  # deterministic
    with pytest.raises(ValueError, match="plant must be 'pcc' or 'twin'"):
        run_tracking(robot, make_tuner("fixed"), "robot", eq15(), tmp_path, label="x")


# A deep single bend (tendon 1 of the proximal segment) and an S-shape of each arm, where the
# paper law's baselines lose the target (docs/workspace_control.md).
DEEP_TENSIONS = {"default": ([30.0, 0, 0, 0, 0, 0], [0, 0, 25.0, 0, 12.0, 0]),
                 "long": ([20.0, 0, 0, 0, 0, 0], [0, 0, 16.0, 0, 8.0, 0])}


@pytest.mark.parametrize("robot_name", ["default", "long"])
@pytest.mark.parametrize("plant_name", ["pcc", "twin"])
@pytest.mark.parametrize("name", ["fixed", "fuzzy"])
def test_compliance_baselines_hold_deep_targets_on_their_plant(name, plant_name, robot_name):
    """Each plant's compliance-law baseline, fixed and fuzzy, from the straight arm: within 2 mm
    of a deep bend and an S-shape 10 s later, tensions within the floor and the working limit."""
    robot = preset(robot_name)
    for T in DEEP_TENSIONS[robot_name]:
        target = PCCStatics(robot).solve(T).tip_m
        tuner, params = make_controller(name, robot_name, plant_name)
        plant = (PCCPlant if plant_name == "pcc" else TwinPlant)(robot, dt_s=params.dt_s)  # at the law's period
        ctl = MTJController(robot, params)
        assert params.law == "compliance"
        m = plant.reset()
        for _ in range(int(round(10.0 / params.dt_s))):
            g = tuner.gains(np.concatenate([m.tip_m, target - m.tip_m, m.tensions_n]), -ctl.velocity)
            T_cmd = ctl.step(m.tip_m, m.tendon_lengths_m, target, np.zeros(3), g)
            assert np.all(T_cmd >= ctl.slack.floor_n - 1e-9) and np.all(T_cmd <= robot.tendons.working_limit_n + 1e-9)
            m = plant.apply(T_cmd)
        assert np.linalg.norm(plant.true_tip_m - target) < 2e-3, (T, np.linalg.norm(plant.true_tip_m - target))


def test_make_controller_picks_the_law_and_the_plants_baseline():
    from tdcr_twin.control.baselines import COMPLIANCE_BASELINES, default_law

    assert default_law("fixed") == default_law("fuzzy") == "compliance" and default_law("drl") == "paper"
    for robot_name in ("default", "long"):
        for plant in ("pcc", "twin"):
            tuner, params = make_controller("fixed", robot_name, plant)
            assert params.law == "compliance" and params.use_h is False
            np.testing.assert_array_equal(tuner.gains(np.zeros(12), np.zeros(3)).as_vector(),
                                          COMPLIANCE_BASELINES[robot_name][plant]["fixed"])
            assert isinstance(make_controller("fuzzy", robot_name, plant)[0], FuzzyGainTuner)
            assert "tune_compliance.py" in COMPLIANCE_BASELINES[robot_name][plant]["provenance"]["command"]
    # the old baselines stay loadable by name: the paper law's, as make_tuner builds them
    tuner, params = make_controller("fixed", "long", "twin", law="paper", dt_s=0.05)
    assert params.law == "paper"
    np.testing.assert_array_equal(tuner.gains(np.zeros(12), np.zeros(3)).as_vector(), BASELINES["long"]["fixed"])
    with pytest.raises(ValueError, match="sets the compliance law's gains"):  # the shipped twin actor's law
        make_controller("drl", "default", "twin", law="paper")
    with pytest.raises(ValueError, match="law must be one of"):
        make_controller("fixed", "default", "twin", law="pid")
    with pytest.raises(ValueError, match="plant must be"):
        make_controller("fixed", "default", "robot")
    with pytest.raises(ValueError, match="explicit gains apply to the fixed controller only"):
        make_controller("fuzzy", "default", "pcc", gains=Gains([1] * 3, [1] * 3, [0] * 3))


def test_a_drl_actor_runs_the_law_its_file_names_and_the_plants_file_is_picked(tmp_path, monkeypatch):
    from tdcr_twin.control import baselines
    from tdcr_twin.control.drl import save_actor
    from tdcr_twin.envs.gain_tuning import MTJGainTuningEnv

    env = MTJGainTuningEnv("default", "pcc", law="compliance", action_map="log_residual", observation="scaled")
    weights = [(np.zeros((4, 12)), np.zeros(4)), (np.zeros((9, 4)), np.zeros(9))]
    path = save_actor(tmp_path / "drl_mtj_default_pcc.npz", weights, env.actor_config())
    tuner, params = make_controller("drl", "default", "pcc", policy=path)
    assert params.law == "compliance" and params.error_limit_m is not None
    np.testing.assert_allclose(tuner.gains(np.r_[np.zeros(5), 0.9, np.ones(6)]).as_vector(),
                               baselines.compliance_gains("default", "pcc").as_vector())
    with pytest.raises(ValueError, match="sets the compliance law's gains"):
        make_controller("drl", "default", "pcc", policy=path, law="paper")
    monkeypatch.setattr(baselines, "POLICIES", tmp_path)
    assert baselines.shipped_policy("default", "pcc") == path
    assert baselines.shipped_policy("default", "twin") == baselines.DEFAULT_POLICY  # no twin file there


def test_the_paper_law_baselines_are_the_tuning_results_as_written_by_write_baselines():
    """One source: the package's table is what training/write_baselines.py makes of the
    tuning records in training/results (no hand edits, no copy in the source)."""
    from tdcr_twin.control.baselines import BASELINES
    from training.write_baselines import table

    assert table() == BASELINES


def test_an_actor_trained_in_the_installed_loop_runs_that_loop():
    """An actor file carries the law parameters it was trained with (``mtj_params``): the drl
    controller then runs the fixed baseline's loop (its period, tendon damping and friction
    terms), not the law's defaults; a file without them runs the defaults, as before."""
    from dataclasses import replace

    from tdcr_twin.control import baselines
    from tdcr_twin.control.drl import DRLGainTuner
    from tdcr_twin.envs.gain_tuning import MTJGainTuningEnv

    def same(a, b):  # MTJParams holds arrays: compare field by field (what law_overrides does)
        return a.law == b.law and baselines.law_overrides(a) == baselines.law_overrides(b)

    _, fixed = make_controller("fixed", "long", "twin")
    assert fixed.tendon_damping_n_s_m > 0 and fixed.dt_s != baselines.compliance_params().dt_s
    overrides = baselines.law_overrides(fixed)
    assert same(baselines.compliance_params(**overrides), fixed)  # what the file carries rebuilds the loop
    assert "tendon_damping_n_s_m" in overrides and "use_h" not in overrides  # only what differs
    assert baselines.law_overrides(baselines.compliance_params()) == {}
    env = MTJGainTuningEnv("long", "twin", randomize=False, law="compliance", action_map="log_residual",
                           observation="scaled", law_params="installed")
    assert same(env.params, fixed)
    weights = [(np.zeros((4, 12)), np.zeros(4)), (np.zeros((9, 4)), np.zeros(9))]
    tuner = DRLGainTuner(weights, env.actor_config())
    assert same(baselines.actor_params(tuner), fixed)
    assert same(baselines.actor_params(tuner, dt_s=0.05), replace(fixed, dt_s=0.05))  # overrides on top
    old = DRLGainTuner(weights, {k: v for k, v in env.actor_config().items() if k != "mtj_params"})
    assert same(baselines.actor_params(old), baselines.compliance_params())
    with pytest.raises(ValueError, match="law_params='installed' needs law='compliance'"):
        MTJGainTuningEnv("long", "twin", law="paper", law_params="installed")
    with pytest.raises(ValueError, match="law_params must be one of"):
        MTJGainTuningEnv("long", "twin", law="compliance", action_map="log_residual", law_params="tuned")
