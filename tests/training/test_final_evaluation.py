"""The final evaluation of a training run: a line per run on stderr (also under --no-progress),
its time in summary.json's wall_s (and final_eval_s), and the report paths the arm's own
(eq. 15 for the default arm, eq. 17 for the long one)."""

import json
import re
import time

import pytest

import training.train_ddpg as train_ddpg
from training.evaluation import ARM_PATHS, report_paths
from training.train_ddpg import main

TINY_VALIDATION = ["--set", "env.plant=pcc", "--set", "collector.total_frames=200", "--set",
                   "collector.frames_per_batch=100", "--set", "collector.init_random_frames=100",
                   "--set", "eval.every_episodes=100", "--set", "eval.trajectory=validation", "--set", "eval.paths=1",
                   "--set", "ddpg.batch_size=16"]
LINE = re.compile(r"^final evaluation: (.+): (\d+\.\d\d) mm \((\d+\.\d) s\)$")


@pytest.mark.parametrize("robot, paths", [
    ("default", ("eq15",)),  # eq. 17's circle is 0.503 m from the base, the arm 0.40 m long
    ("long", ("eq17",)),  # bench/studies/transfer.py measures it there
    ("rao2021", ("eq15",)),  # no entry of ARM_PATHS: the paper paths in its workspace (2 x 0.2 m)
])
def test_the_report_paths_are_the_arms_own(robot, paths):
    assert (robot in ARM_PATHS) == (robot != "rao2021")  # rao2021 takes the workspace check
    assert report_paths(robot) == paths


def test_the_final_evaluation_prints_each_run_counts_in_wall_s_and_reports_the_arms_path(tmp_path, capsys,
                                                                                        monkeypatch):
    marks = {}
    learn, write_summary = train_ddpg.learn, train_ddpg.write_summary

    def learn_timed(cfg, agent, rb, env, state, *args, **kwargs):
        finite = learn(cfg, agent, rb, env, state, *args, **kwargs)
        marks["learned"], marks["learn_wall_s"] = time.perf_counter(), state["wall_s"]
        return finite

    def write_summary_timed(*args, **kwargs):
        marks["summary"] = time.perf_counter()
        return write_summary(*args, **kwargs)

    monkeypatch.setattr(train_ddpg, "learn", learn_timed)
    monkeypatch.setattr(train_ddpg, "write_summary", write_summary_timed)
    out = tmp_path / "run"
    assert main(["--out", str(out), "--no-progress", *TINY_VALIDATION]) == 0
    summary = json.loads((out / "summary.json").read_text())
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("final evaluation: ")]
    assert lines[0] == "final evaluation: the last actor on 1 validation path, then the best actor on eq15"
    assert re.fullmatch(r"final evaluation: done in \d+\.\d s", lines[-1]), lines[-1]
    drawn = re.fullmatch(r"final evaluation: 1 validation path of seed 1 ready \((\d+\.\d) s\)", lines[1])
    assert drawn, lines
    runs = [LINE.match(ln) for ln in lines[2:-1]]
    assert all(runs), lines
    assert [m.group(1) for m in runs] == ["validation path 1/1, PCC plant", "eq15 (report only)"]
    # the lines' numbers are the summary's
    assert float(runs[0].group(2)) == pytest.approx(summary["eval_rmse_mm_last"], abs=0.006)
    assert set(summary["report_only_rmse_mm"]) == {"eq15"}  # the default arm's path, not eq17
    assert float(runs[1].group(2)) == pytest.approx(summary["report_only_rmse_mm"]["eq15"], abs=0.006)
    # the time: the runs' within final_eval_s, which is within the span after training and in wall_s
    span = marks["summary"] - marks["learned"]
    noted_s = float(drawn.group(1)) + sum(float(m.group(3)) for m in runs)
    assert noted_s - 0.15 <= summary["final_eval_s"] <= span + 0.05
    assert summary["final_eval_s"] > 0.2  # two real tracking runs
    assert summary["wall_s"] >= marks["learn_wall_s"] + summary["final_eval_s"] - 0.1


def test_an_untrained_residual_actor_in_the_installed_loop_scores_as_the_fixed_baseline_on_the_robust_family(tmp_path):
    """The validation DDPG selects on (``eval.family="robust"``) is the searches' cost: an actor
    whose output is zero (the residual's baseline) and that carries the installed loop scores
    exactly what ``tune_compliance.set_cost`` gives the fixed baseline on the same plants."""
    import numpy as np

    from tdcr_twin.control.baselines import make_controller
    from tdcr_twin.control.drl import save_actor
    from tdcr_twin.envs.gain_tuning import MTJGainTuningEnv, training_pool
    from tdcr_twin.robot import load
    from training.evaluation import evaluate_validation
    from training.tune_compliance import PlantSet, set_cost

    env = MTJGainTuningEnv("default", "twin", randomize=False, law="compliance", action_map="log_residual",
                           observation="scaled+history", reference="training", law_params="installed")
    n_in = len(env.actor_config()["obs_scale"])
    actor = save_actor(tmp_path / "zero.npz", [(np.ones((4, n_in)), np.zeros(4)), (np.zeros((9, 4)), np.zeros(9))],
                       env.actor_config())
    v = evaluate_validation(actor, "default", 1, 1, family="robust")
    robot = load("default")
    tuner, params = make_controller("fixed", "default", "twin")
    expected = set_cost(robot, params, lambda k: tuner, PlantSet(robot, "twin", 3, 1, "robust", dt_s=params.dt_s),
                        training_pool(robot, 1, 1))
    assert v["runs"] == 8 and v["mean_m"] == pytest.approx(expected, rel=1e-9)
    assert v["mean_m"] > v["nominal_m"]  # the worst run weighs in
