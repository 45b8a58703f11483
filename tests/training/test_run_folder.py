"""training/run_folder.py: what a training run keeps in its folder. The per-episode rows from
collected batches (discounted returns against their closed form, the critic's Q at the
episode's first transition, episodes that span batches and workers, one begun before a
resume),
the logs appended across a resume with one header, the trim that a resume makes, the
finished-run check and the training figure."""

import csv
import json
import math

import pytest
import torch
from tensordict import TensorDict

from training import run_folder as rf


def batch(rewards, dones, inits, obs, episode_rewards, step_counts):
    """A collector batch of one worker's row: per step its reward, done, is_init and observation."""
    n = len(rewards)
    col = lambda v, dtype=torch.float32: torch.tensor(v, dtype=dtype).reshape(n, 1)  # noqa: E731
    return TensorDict({
        "observation": col(obs), "action": torch.zeros(n, 1), "is_init": col(inits, torch.bool),
        "next": TensorDict({"reward": col(rewards), "done": col(dones, torch.bool),
                            "episode_reward": col(episode_rewards), "step_count": col(step_counts, torch.int64)},
                           batch_size=[n]),
    }, batch_size=[n])


class Rows:
    """The rows that ``EpisodeLog`` hands to its log, and how often it flushed."""

    def __init__(self):
        self.rows, self.flushes = [], 0

    def episode(self, row, frames):
        self.rows.append(row)

    def flush(self):
        self.flushes += 1


def critic(td):
    """Q(s, a) = 10 s: enough to see which transition it was given."""
    return TensorDict({"state_action_value": 10.0 * td["observation"]}, batch_size=td.batch_size)


def test_episodes_spanning_batches_get_their_closed_form_returns_and_the_first_q():
    rows, state, gamma = Rows(), {"episodes": 0, "frames": 0}, 0.9
    log = rf.EpisodeLog(critic, gamma, rows, state)
    # a resumed run: its first batch begins inside an episode (no is_init), which ends at step 2
    state["frames"] = 4
    log.add(batch([1.0, 2.0, 3.0, 4.0], [0, 1, 0, 0], [0, 0, 1, 0], [0.1, 0.2, 0.3, 0.4], [7, 9, 3, 7], [5, 6, 1, 2]), 1.5)
    assert len(rows.rows) == 1 and rows.flushes == 1
    ep, frames, ret, steps, disc, q0, wall = rows.rows[0]
    assert (ep, frames, ret, steps, wall) == (1, 4, 9.0, 6, 1.5)
    assert math.isnan(disc) and math.isnan(q0)  # begun before the run: neither can be known
    # the episode begun at step 3 goes on into the next batch and ends there
    state["frames"] = 7
    log.add(batch([5.0, 6.0, 1.0], [0, 1, 0], [0, 0, 1], [0.5, 0.6, 0.7], [12, 18, 1], [3, 4, 1]), 2.5)
    ep, frames, ret, steps, disc, q0, wall = rows.rows[1]
    assert (ep, frames, ret, steps, wall) == (2, 7, 18.0, 4, 2.5)
    assert disc == pytest.approx(3 + gamma * 4 + gamma**2 * 5 + gamma**3 * 6)
    assert q0 == pytest.approx(3.0)  # the critic at the episode's first transition (observation 0.3)
    assert state["episodes"] == 2


def test_two_workers_episodes_are_carried_on_row_by_row():
    """Each worker's row (the batch's leading dimension) keeps its own episode under way from
    one batch to the next: a mix-up of the rows would sum the wrong rewards and ask the critic
    about the other worker's first transition."""
    rows, state, gamma = Rows(), {"episodes": 0, "frames": 4}, 0.5
    log = rf.EpisodeLog(critic, gamma, rows, state)
    # worker 0: an episode from its step 0 that ends at step 1, then one begun at step 2 that
    # goes on; worker 1: one begun at step 0 that goes on through the whole batch
    a = batch([1.0, 2.0, 3.0], [0, 1, 0], [1, 0, 1], [0.1, 0.2, 0.3], [1, 3, 3], [1, 2, 1])
    b = batch([10.0, 20.0, 30.0], [0, 0, 0], [1, 0, 0], [0.4, 0.5, 0.6], [10, 30, 60], [1, 2, 3])
    log.add(torch.stack([a, b]), 0.0)
    assert len(rows.rows) == 1 and rows.rows[0][4] == pytest.approx(1 + gamma * 2) and rows.rows[0][5] == pytest.approx(1.0)
    # the next batch: both episodes under way end, worker 1's first
    a = batch([4.0, 5.0], [0, 1], [0, 0], [0.7, 0.8], [7, 12], [2, 3])
    b = batch([40.0, 1.0], [1, 0], [0, 1], [0.9, 0.95], [100, 1], [4, 1])
    log.add(torch.stack([a, b]), 1.0)
    # row by row: worker 0's second episode (ends at the batch's step 1), then worker 1's (step 0)
    by_q = {round(r[5], 6): r for r in rows.rows[1:]}
    assert set(by_q) == {3.0, 4.0}  # the critic saw each episode's own first transition (obs 0.3, 0.4)
    assert by_q[3.0][4] == pytest.approx(3 + gamma * 4 + gamma**2 * 5)
    assert by_q[4.0][4] == pytest.approx(10 + gamma * 20 + gamma**2 * 30 + gamma**3 * 40)
    assert [r[3] for r in rows.rows] == [2, 3, 4] and [r[5] for r in rows.rows[1:]] == pytest.approx([3.0, 4.0])
    assert state["episodes"] == 3


def test_the_logs_keep_one_header_across_a_resume_and_the_trim_drops_what_the_checkpoint_lacks(tmp_path):
    for first in (1, 3):  # a run, then its resume, appending to the same files
        with rf.RunLog(tmp_path) as log:
            for ep in (first, first + 1):
                log.episode([ep, 10 * ep, -1.0, 20, -0.5, -0.4, 0.1], 10 * ep)
            log.flush()
            log.evaluation([first + 1, 10 * first + 10, 5.0, 1.0, 2.0, 3.0, 9.0], 10 * first + 10)
            with open(tmp_path / "eval.csv", newline="") as f:  # written at once, the run still open
                assert list(csv.reader(f))[-1][0] == str(first + 1)
    with open(tmp_path / "log.csv", newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == rf.EPISODE_COLUMNS and [r[0] for r in rows[1:]] == ["1", "2", "3", "4"]
    with open(tmp_path / "eval.csv", newline="") as f:
        assert [r[0] for r in csv.reader(f)] == ["episode", "2", "4"]
    assert any((tmp_path / "tensorboard").rglob("events.out.tfevents.*"))
    rf.trim_log(tmp_path / "log.csv", 2)  # the checkpoint was written after episode 2
    with open(tmp_path / "log.csv", newline="") as f:
        assert [r[0] for r in csv.reader(f)] == ["episode", "1", "2"]
    rf.trim_log(tmp_path / "none.csv", 2)  # no log yet: nothing to trim, nothing made
    assert not (tmp_path / "none.csv").exists()


def test_config_command_finished_and_the_figure(tmp_path):
    out = tmp_path / "run"
    rf.write_config(out, {"env": {"plant": "pcc"}, "eval": {"trajectory": "validation"}}, "python train.py --x")
    rf.write_config(out, {"env": {"plant": "pcc"}, "eval": {"trajectory": "validation"}}, None)  # --resume
    assert (out / "command.txt").read_text() == "python train.py --x\n"  # the first command is kept
    assert not rf.finished(out, 100)
    (out / "summary.json").write_text("{not json")
    assert not rf.finished(out, 100)
    (out / "summary.json").write_text(json.dumps({"frames": 100}))
    assert rf.finished(out, 100) and not rf.finished(out, 200)
    with rf.RunLog(out):
        pass
    assert rf.plot_training(out) is None  # no episode yet: no figure
    with rf.RunLog(out) as log:
        for ep in range(1, 31):
            log.episode([ep, 10 * ep, -30.0 + ep, 20, -3.0 + 0.1 * ep, -3.1 + 0.1 * ep, float(ep)], 10 * ep)
        log.evaluation([30, 300, 5.0, 1.0, 2.0, 3.0, 9.0], 300)
    png = rf.plot_training(out)
    assert png == out / "training.png" and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
