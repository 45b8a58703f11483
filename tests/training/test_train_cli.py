"""The training command line tells the truth: every config value is checked against its type
and range before anything is written (exit status 2, one line, no run folder), ``--out`` on a
file and ``--resume`` without a checkpoint are refused the same way, and Ctrl-C (SIGINT) to a
real training process saves the checkpoint, says so and exits with 130, and ``--resume``
continues from there. The validation tests run ``main`` in this process without torch."""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from training.config import DEFAULT_CONFIG, SCHEMA, apply_overrides, validate_config
from training.interrupts import ctrl_c_held
from training.train_ddpg import main

ROOT = Path(__file__).resolve().parents[2]
TINY = ["--set", "env.plant=pcc", "--set", "collector.total_frames=400", "--set", "collector.frames_per_batch=100",
        "--set", "collector.init_random_frames=100", "--set", "eval.every_episodes=100",
        "--set", "eval.duration_s=0.5", "--set", "ddpg.batch_size=16"]


def refused(capsys, out: Path, *args) -> str:
    """Run main with ``args``: it must exit with status 2, write one line to stderr (argparse's
    form) and make no run folder. Returns the line."""
    existed = out.exists()
    with pytest.raises(SystemExit) as exc:
        main(["--out", str(out), "--no-progress", *args])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("train_ddpg.py: error: "), err
    assert out.exists() == existed
    return err.strip()


def test_non_number_total_frames_is_refused_in_one_line_without_a_run_folder(tmp_path, capsys):
    line = refused(capsys, tmp_path / "run", *TINY, "--set", "collector.total_frames=abc")
    assert line == "train_ddpg.py: error: --set collector.total_frames: expected an integer >= 1, got 'abc'"


@pytest.mark.parametrize("item, says", [
    ("collector.total_frames=-5", "expected an integer >= 1, got -5"),
    ("collector.total_frames=0", "expected an integer >= 1, got 0"),
    ("collector.total_frames=1.5", "expected an integer >= 1, got 1.5"),
    ("collector.total_frames=true", "expected an integer >= 1, got True"),
    ("collector.frames_per_batch=0", "expected an integer >= 1"),
    ("collector.init_random_frames=-1", "expected an integer >= 0"),
    ("collector.workers=0", "expected an integer >= 1"),
    ("collector.backend=gpu", "expected one of 'auto', 'local', 'multiprocess', 'async', 'ray', got 'gpu'"),
    ("collector.ray_cpus_per_worker=-1", "expected a number >= 0"),
    ("ddpg.gamma=1", "expected a number in (0, 1), got 1"),
    ("ddpg.gamma=0", "expected a number in (0, 1), got 0"),
    ("ddpg.tau=0", "expected a number in (0, 1], got 0"),
    ("ddpg.tau=1.01", "expected a number in (0, 1], got 1.01"),
    ("ddpg.lr_actor=0", "expected a number > 0"),
    ("ddpg.lr_critic=-1e-3", "expected a number > 0"),
    ("ddpg.lr_critic=NaN", "expected a number > 0, got nan"),
    ("ddpg.batch_size=0", "expected an integer >= 1"),
    ("ddpg.buffer_size=0", "expected an integer >= 1"),
    ("ddpg.updates_per_frame=0", "expected a number > 0"),
    ("ddpg.update=fast", "expected one of 'direct', 'torchrl', got 'fast'"),
    ("exploration.kind=eps", "expected one of 'gaussian', 'ou'"),
    ("exploration.sigma_init=-0.1", "expected a number >= 0"),
    ("exploration.annealing_fraction=1.5", "expected a number in [0, 1]"),
    ("eval.every_episodes=0", "expected an integer >= 1"),
    ("eval.duration_s=0", "expected null or a number > 0"),
    ("eval.trajectory=no_such_path.csv", "neither a built-in path (eq15, eq17) nor an existing file"),
    ("checkpoint.every_episodes=0", "expected an integer >= 1"),
    ("env.plant=real", "expected one of 'twin', 'pcc', 'mixed', got 'real'"),
    ("env.robot=no_such_robot", "neither a preset"),
    ("env.randomize=yes", "expected true or false, got 'yes'"),
    ("env.n_moves=0", "expected an integer >= 1"),
    ("env.ranges=[0, 1]", "expected null or a JSON object"),
    ('env.ranges={"damping_scale": [2, 1]}', "low <= high"),
    ("threads=0", "expected an integer >= 1"),
    ("seed=-1", "expected an integer in [0, 4294967295], got -1"),
])
def test_every_bad_set_value_is_refused_with_what_is_allowed(tmp_path, capsys, item, says):
    line = refused(capsys, tmp_path / "run", *TINY, "--set", item)
    assert line.startswith(f"train_ddpg.py: error: --set {item.partition('=')[0]}: ") and says in line, line


@pytest.mark.parametrize("item, says", [
    ("ddpg.gama=0.9", "unknown key 'gama' (keys: action_l2, actor_delay_frames, allow_no_updates, batch_size, "
                      "buffer_size, gamma,"),
    ("ddpgs.gamma=0.9", "no config group 'ddpgs'"),
    ("ddpg=1", "'ddpg' is a group of keys"),
    ("ddpg.gamma", "--set needs group.key=value, got 'ddpg.gamma'"),
])
def test_unknown_keys_and_malformed_items_are_refused(tmp_path, capsys, item, says):
    assert says in refused(capsys, tmp_path / "run", *TINY, "--set", item)


@pytest.mark.parametrize("sets, says", [
    (["ddpg.buffer_size=32", "ddpg.batch_size=64"], "ddpg.buffer_size (32) must be >= ddpg.batch_size (64)"),
    (["exploration.sigma_end=0.5"], "exploration.sigma_end (0.5) must be <= exploration.sigma_init (0.3)"),
    (["exploration.kind=ou", "exploration.sigma_init=0", "exploration.sigma_end=0"],
     "exploration.sigma_init must be > 0 for kind 'ou'"),
    (["collector.total_frames=450"], "collector.total_frames (450) must be a multiple of collector.frames_per_batch"),
    (["collector.workers=3"], "collector.frames_per_batch (100) must be a multiple of the number of workers (3)"),
    (["collector.backend=local", "collector.workers=2"], "--collector local runs one environment"),
    (["collector.ray_address=auto"], "--ray-address is for --collector ray"),
    (["eval.margin=true"], "eval.margin needs eval.trajectory='validation'"),
    (["eval.family=robust"], "eval.family 'robust' needs eval.trajectory='validation' and env.plant='twin'"),
    (["collector.total_frames=100"], "collector.total_frames (100) must be > collector.init_random_frames (100): "
                                     "the run would make no DDPG update"),
    (["ddpg.batch_size=256", "collector.total_frames=200"],
     "collector.total_frames (200) must be >= ddpg.batch_size (256): the run would make no DDPG update"),
    (["ddpg.updates_per_frame=0.005"], "ddpg.updates_per_frame x collector.frames_per_batch (0.005 x 100) must be >= 1"),
])
def test_keys_that_depend_on_each_other_are_checked_together(tmp_path, capsys, sets, says):
    line = refused(capsys, tmp_path / "run", *TINY, *[a for s in sets for a in ("--set", s)])
    assert says in line, line


def test_a_run_that_would_make_no_update_is_refused_unless_allowed(tmp_path, capsys):
    """The issue's command: the default config's 2000 random frames and 1000 frames in all would
    train nothing and ship an untrained actor_best.npz; ddpg.allow_no_updates lets it through."""
    line = refused(capsys, tmp_path / "run", "--set", "collector.total_frames=1000")
    assert line == ("train_ddpg.py: error: collector.total_frames (1000) must be > collector.init_random_frames "
                    "(2000): the run would make no DDPG update and export an untrained actor (set "
                    "ddpg.allow_no_updates=true for a run that only collects)")
    allowed = validate_config(apply_overrides(DEFAULT_CONFIG, ["collector.total_frames=1000",
                                                              "ddpg.allow_no_updates=true"]))
    assert allowed["collector"]["total_frames"] == 1000
    # the boundary: one batch past the random frames is a run with updates
    assert validate_config(apply_overrides(DEFAULT_CONFIG, ["collector.total_frames=2200"]))


def test_an_allowed_run_without_updates_says_so(tmp_path, capsys):
    """ddpg.allow_no_updates (a run that only collects): 0 updates, exit 0 and a line saying so.
    (The check's boundary is the loop's: one batch more, 200 frames, updates: the next tests.)"""
    out = tmp_path / "collect_only"
    assert main(["--out", str(out), "--no-progress", *TINY, "--set", "collector.total_frames=100",
                 "--set", "ddpg.allow_no_updates=true"]) == 0
    assert json.loads((out / "summary.json").read_text())["updates"] == 0
    assert "train_ddpg.py: note: the run made no DDPG update (100 frames" in capsys.readouterr().err


def test_options_and_config_files_are_checked_like_set(tmp_path, capsys):
    out = tmp_path / "run"
    assert refused(capsys, out, *TINY, "--seed", "-3").endswith(
        "--seed: expected an integer in [0, 4294967295], got -3")
    assert refused(capsys, out, *TINY, "--workers", "0").endswith("--workers: expected an integer >= 1, got 0")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"ddpg": {"tau": 0}}))
    assert refused(capsys, out, "--config", str(bad)).endswith(
        f"--config {bad}: ddpg.tau: expected a number in (0, 1], got 0")
    bad.write_text(json.dumps({"optimizer": {"lr": 1}}))
    assert "optimizer: unknown key 'optimizer'" in refused(capsys, out, "--config", str(bad))
    bad.write_text("{not json")
    assert f"--config: {bad} is not JSON" in refused(capsys, out, "--config", str(bad))
    assert "--config: cannot read" in refused(capsys, out, "--config", str(tmp_path / "missing.json"))


def test_further_env_keys_are_the_environments_and_it_checks_them(tmp_path, capsys):
    out = tmp_path / "run"
    line = refused(capsys, out, *TINY, "--set", "env.n_move=3")
    assert "unknown key 'n_move'" in line and "n_moves" in line and "gain_span" in line
    line = refused(capsys, out, *TINY, "--set", "env.move_s=[3, 1]")
    assert line == ("train_ddpg.py: error: env: the environment refuses env.move_s=[3, 1]: "
                    "move_s must be (low, high) with 0 < low <= high, got [3, 1]")
    cfg = validate_config(apply_overrides(DEFAULT_CONFIG, ["env.plant=pcc", "env.move_s=[0.5, 1.0]"]))
    assert cfg["env"]["move_s"] == [0.5, 1.0]


def test_out_on_a_file_and_resume_without_a_checkpoint_are_refused(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("not a run folder")
    assert refused(capsys, afile, *TINY) == f"train_ddpg.py: error: --out {afile}: it is a file, not a folder"
    with pytest.raises(SystemExit) as exc:
        main(["--out", str(afile / "run"), *TINY])
    assert exc.value.code == 2 and f"{afile} is a file, not a folder" in capsys.readouterr().err
    assert afile.read_text() == "not a run folder"
    line = refused(capsys, tmp_path / "none", "--resume")
    assert line == f"train_ddpg.py: error: --resume: no checkpoint at {tmp_path / 'none' / 'checkpoint.pt'}"


def test_values_are_json_or_bare_strings_and_integral_numbers_count_as_integers(tmp_path):
    cfg = apply_overrides(DEFAULT_CONFIG, ["env.plant=pcc", "collector.total_frames=1e5", "eval.duration_s=null",
                                           'env.robot="long"', "ddpg.lr_actor=3e-4", "collector.ray_address=auto"])
    assert cfg["env"]["plant"] == "pcc" and cfg["env"]["robot"] == "long" and cfg["eval"]["duration_s"] is None
    assert cfg["collector"]["total_frames"] == 100_000 and type(cfg["collector"]["total_frames"]) is int
    assert cfg["ddpg"]["lr_actor"] == 3e-4 and cfg["collector"]["ray_address"] == "auto"
    csv_path = tmp_path / "path.csv"
    csv_path.write_text("t,x,y,z\n0,0,0,0.2\n1,0.01,0,0.2\n")
    assert apply_overrides(DEFAULT_CONFIG, [f"eval.trajectory={csv_path}"])["eval"]["trajectory"] == str(csv_path)


def test_the_schema_covers_every_config_key_and_the_defaults_are_allowed():
    for group, keys in DEFAULT_CONFIG.items():
        if isinstance(keys, dict):
            assert set(keys) <= set(SCHEMA[group]), group
        else:
            assert group in SCHEMA
    assert set(SCHEMA) == set(DEFAULT_CONFIG)
    assert validate_config(DEFAULT_CONFIG) == DEFAULT_CONFIG


def test_ctrl_c_held_lets_the_block_finish_then_interrupts(capsys):
    before = signal.getsignal(signal.SIGINT)  # not always Python's default: Ray Tune, run earlier, sets its own
    if not callable(before):
        signal.signal(signal.SIGINT, before := signal.default_int_handler)
    done = []
    with pytest.raises(KeyboardInterrupt):
        with ctrl_c_held("writing the checkpoint first"):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)  # the handler runs here
            done.append(True)
    assert done == [True]
    assert "writing the checkpoint first" in capsys.readouterr().err
    assert signal.getsignal(signal.SIGINT) is before  # put back


def test_ctrl_c_before_training_says_what_there_is_to_resume(tmp_path, capsys, monkeypatch):
    import training.train_ddpg as train_ddpg

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(train_ddpg, "train", interrupted)
    out = tmp_path / "run"
    assert main(["--out", str(out), "--no-progress", *TINY]) == 130
    assert capsys.readouterr().err == ("interrupted before the first checkpoint: nothing to resume, "
                                       "run the command again\n")
    (out / "checkpoint.pt").write_bytes(b"a checkpoint")  # configure only checks that it is there
    assert main(["--out", str(out), "--no-progress", "--resume"]) == 130
    assert capsys.readouterr().err == ("interrupted before training resumed: the checkpoint is as it was, continue "
                                       f"with --resume (python training/train_ddpg.py --out {out} --resume)\n")
    for option in (["--seed", "1"], ["--config", str(out / "config.json")]):
        line = refused(capsys, out, "--resume", *option)
        assert line.endswith(f"{option[0]}: a resumed run keeps its config.json (and seed); change values with --set")


def test_ctrl_c_saves_the_checkpoint_exits_130_and_resume_continues(tmp_path):
    """A real training process: SIGINT once it has written a checkpoint, and again right after
    (while it shuts down and saves): status 130, the message, no traceback; the checkpoint
    holds the frames the message names and --resume continues from them."""
    import torch

    out = tmp_path / "run"
    cmd = [sys.executable, str(ROOT / "training" / "train_ddpg.py"), "--out", str(out), "--no-progress", *TINY,
           "--set", "collector.total_frames=1000000", "--set", "checkpoint.every_episodes=1"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 240
        while not (out / "checkpoint.pt").exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGINT)
        time.sleep(0.1)
        proc.send_signal(signal.SIGINT)  # impatient: the save must finish all the same
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err, err
    m = re.search(r"^interrupted at (\d+) frames, checkpoint saved, continue with --resume", err, re.M)
    assert m, err
    frames = int(m.group(1))
    assert frames >= 100 and not (out / "checkpoint.tmp").exists()
    assert torch.load(out / "checkpoint.pt", weights_only=False)["state"]["frames"] == frames
    more = f"collector.total_frames={frames + 200}"
    assert main(["--out", str(out), "--no-progress", "--resume", "--set", more]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == frames + 200


def test_resume_of_a_finished_run_has_nothing_to_do_and_finishes_an_interrupted_final_evaluation(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["--out", str(out), "--no-progress", *TINY, "--set", "collector.total_frames=200"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["updates"] == 100  # one batch past the random frames: updates (config.no_update_problem)
    assert "no DDPG update" not in capsys.readouterr().err
    assert main(["--out", str(out), "--no-progress", "--resume"]) == 0
    assert "nothing left to do" in capsys.readouterr().err
    (out / "summary.json").unlink()  # as if Ctrl-C came in the final evaluation
    assert main(["--out", str(out), "--no-progress", "--resume"]) == 0
    again = json.loads((out / "summary.json").read_text())
    assert again["frames"] == summary["frames"] == 200 and again["updates"] == summary["updates"]
