"""What a DDPG training run keeps in its folder (``--out``), and the readers that resume and
finish it: ``config.json`` and ``command.txt`` (``write_config``), ``log.csv``, ``eval.csv``
and TensorBoard events (``RunLog``; ``EpisodeLog`` makes the per-episode rows from the
collected batches), ``checkpoint.pt`` (``Checkpoint``), ``summary.json`` (``finished``) and
``training.png`` (``plot_training``).

torch, TorchRL, NumPy and matplotlib are imported when they are used, not with this module.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

from training.config import VALIDATION
from training.interrupts import ctrl_c_held

EPISODE_COLUMNS = ["episode", "frames", "return", "steps", "discounted_return", "q_start", "wall_s"]
EVAL_COLUMNS = ["episode", "frames", "rmse_mm", "rmse_x_mm", "rmse_y_mm", "rmse_z_mm", "max_mm"]


def write_config(out: Path, cfg: dict, command: str | None) -> None:
    """Make the run folder and write the run's checked config (``config.json``) and, for a new
    run, the ``command`` that started it (``command.txt``; None on ``--resume``: the first
    command is kept)."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(cfg, indent=2))
    if command is not None:
        (out / "command.txt").write_text(command + "\n")


def _append_csv(path: Path, columns: list[str]):
    """``path`` opened to append rows, with the header row if it is new: (file, writer)."""
    new = not path.exists()
    f = open(path, "a", newline="")
    writer = csv.writer(f)
    if new:
        writer.writerow(columns)
    return f, writer


class RunLog:
    """The run's logs in ``out``, appended to on ``--resume``: ``log.csv`` (a row per episode,
    ``EPISODE_COLUMNS``), ``eval.csv`` (a row per evaluation, ``EVAL_COLUMNS``, mm) and the
    TensorBoard events (``tensorboard/``: ``train/return``, ``train/steps``, ``eval/rmse_mm``
    and what else ``scalar`` is given), all at the run's frame count. A context manager that
    closes the files."""

    def __init__(self, out: Path):
        from torchrl.record.loggers import TensorboardLogger

        self.tb = TensorboardLogger(exp_name="ddpg", log_dir=str(out / "tensorboard"))
        self._episodes_file, self._episodes = _append_csv(out / "log.csv", EPISODE_COLUMNS)
        self._evals_file, self._evals = _append_csv(out / "eval.csv", EVAL_COLUMNS)

    def episode(self, row: list, frames: int) -> None:
        """One ``log.csv`` row (``EPISODE_COLUMNS``); written out by ``flush``."""
        self._episodes.writerow(row)
        self.tb.log_scalar("train/return", row[2], step=frames)
        self.tb.log_scalar("train/steps", row[3], step=frames)

    def flush(self) -> None:
        self._episodes_file.flush()

    def evaluation(self, row: list, frames: int) -> None:
        """One ``eval.csv`` row (``EVAL_COLUMNS``), written out at once."""
        self._evals.writerow(row)
        self._evals_file.flush()
        self.tb.log_scalar("eval/rmse_mm", row[2], step=frames)

    def scalar(self, name: str, value: float, frames: int) -> None:
        self.tb.log_scalar(name, value, step=frames)

    def close(self) -> None:
        self._episodes_file.close()
        self._evals_file.close()

    def __enter__(self) -> RunLog:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class EpisodeLog:
    """The episodes that end in the collected batches, counted in ``state["episodes"]`` and
    logged (``RunLog.episode``): return, steps, discounted return (``gamma``) and the critic's
    Q at the episode's first transition (NaN for the two if the episode began before the
    run: resumed). Episodes span batches: each worker's row (the batch's leading dimension,
    one for the local collector) is carried on to the next batch."""

    def __init__(self, critic, gamma: float, log: RunLog, state: dict):
        self.critic, self.gamma, self.log, self.state = critic, gamma, log, state
        self._pending = {}  # per worker row: the rewards of the episode under way and its first transition

    def add(self, batch, wall_s: float) -> None:
        """Log the episodes that end in ``batch`` (``wall_s``: the training time, logged with them)."""
        import torch

        rows = batch.reshape(-1, batch.shape[-1]) if batch.ndim > 1 else batch.unsqueeze(0)
        for r in range(rows.shape[0]):
            row = rows[r]
            done, rewards = row["next", "done"].reshape(-1), row["next", "reward"].reshape(-1)
            init = row["is_init"].reshape(-1)
            for t in range(row.shape[0]):
                if bool(init[t]) or r not in self._pending:
                    self._pending[r] = {"rewards": [], "td0": row[t:t + 1].clone() if bool(init[t]) else None}
                self._pending[r]["rewards"].append(float(rewards[t]))
                if not bool(done[t]):
                    continue
                ep = self._pending.pop(r)
                disc, q0 = float("nan"), float("nan")
                if ep["td0"] is not None:  # seen from its first step
                    disc = float(sum(self.gamma**i * x for i, x in enumerate(ep["rewards"])))
                    with torch.no_grad():
                        q0 = float(self.critic(ep["td0"])["state_action_value"].squeeze())
                self.state["episodes"] += 1
                ret = float(row["next", "episode_reward"].reshape(-1)[t])
                steps = int(row["next", "step_count"].reshape(-1)[t])
                self.log.episode([self.state["episodes"], self.state["frames"], ret, steps, disc, q0, wall_s],
                                 self.state["frames"])
        self.log.flush()


class Checkpoint:
    """``checkpoint.pt`` at ``path``: the updater's networks, target networks and optimizers,
    the exploration noise's annealing, the replay buffer, torch's generator and the run's
    counters (``state``). ``saved["frames"]`` is kept at the frame count of the one on disk."""

    def __init__(self, path: Path, agent, replay_buffer, saved: dict):
        self.path, self.agent, self.rb, self.saved = path, agent, replay_buffer, saved

    def save(self, state: dict) -> None:
        """Write the checkpoint (Ctrl-C held back meanwhile), never half-written: into a
        temporary file that then replaces the old one."""
        import torch

        tmp = self.path.with_suffix(".tmp")
        with ctrl_c_held("Ctrl-C: writing the checkpoint first"):
            torch.save({"updater": self.agent.updater.state_dict(), "noise": self.agent.noise.state_dict(),
                        "replay_buffer": self.rb.state_dict(), "rng": {"torch": torch.get_rng_state()},
                        "state": state}, tmp)
            os.replace(tmp, self.path)
            self.saved["frames"] = state["frames"]

    def load(self) -> dict:
        """Restore what ``save`` wrote; returns the run's counters. (Checkpoints written before
        also hold Python's and NumPy's global random states: nothing in training draws from
        those, they are not restored.)"""
        import torch

        ck = torch.load(self.path, weights_only=False)
        self.agent.updater.load_state_dict(ck["updater"])
        self.agent.noise.load_state_dict(ck["noise"])
        self.rb.load_state_dict(ck["replay_buffer"])
        torch.set_rng_state(ck["rng"]["torch"])
        self.saved["frames"] = ck["state"]["frames"]
        return ck["state"]


def trim_log(path: Path, episodes: int) -> None:
    """Drop the rows of a per-episode CSV beyond ``episodes`` (written after the checkpoint)."""
    if not path.exists():
        return
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    kept = rows[:1] + [r for r in rows[1:] if r and int(r[0]) <= episodes]
    if len(kept) != len(rows):
        with open(path, "w", newline="") as f:
            csv.writer(f).writerows(kept)


def finished(out: Path, frames: int) -> bool:
    """Whether the run in ``out`` ended at ``frames`` with its final evaluation and summary.json
    (not if it was interrupted after training, in the final evaluation)."""
    try:
        return json.loads((out / "summary.json").read_text())["frames"] == frames
    except (OSError, ValueError, KeyError, TypeError):
        return False


def plot_training(out: Path) -> Path | None:
    import numpy as np

    from tdcr_twin.plots import subplots

    with open(out / "log.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return None
    ep = np.array([int(r["episode"]) for r in rows])
    ret = np.array([float(r["return"]) for r in rows])
    steps = np.array([int(r["steps"]) for r in rows])
    disc = np.array([float(r["discounted_return"]) for r in rows])
    q0 = np.array([float(r["q_start"]) for r in rows])
    win = max(1, min(50, len(ret) // 5))
    ma = np.convolve(ret, np.ones(win) / win, mode="valid")
    fig, ax = subplots(1, 3, figsize=(15, 4), constrained_layout=True)
    ax[0].plot(ep, ret, lw=0.6, alpha=0.5, label="episode return")
    ax[0].plot(ep[win - 1:], ma, lw=1.5, label=f"moving average ({win})")
    ax[0].set_ylabel("return")
    ax[1].plot(ep, steps, lw=0.8)
    ax[1].set_ylabel("steps per episode")
    ok = np.isfinite(disc) & np.isfinite(q0)  # episodes seen from their first step
    if ok.sum() >= win:
        e_ok = ep[ok][win - 1:]
        ax[2].plot(e_ok, np.convolve(disc[ok], np.ones(win) / win, mode="valid"), label="discounted return (avg)")
        ax[2].plot(e_ok, np.convolve(q0[ok], np.ones(win) / win, mode="valid"), label="critic Q(s0, a0) (avg)")
    ax[2].set_ylabel("return")
    for a in ax:
        a.set_xlabel("episode")
        a.grid(alpha=0.3)
    ax[0].legend()
    ax[2].legend()
    try:  # what the run trained on and was evaluated on, for the labels
        cfg = json.loads((out / "config.json").read_text())
    except (OSError, ValueError):
        cfg = {}
    plant = {"pcc": "the PCC plant", "mixed": "the twin and the PCC plant"}.get(cfg.get("env", {}).get("plant"), "the twin")
    trajectory = cfg.get("eval", {}).get("trajectory", "eq15")
    label = "validation paths, mean RMSE" if trajectory == VALIDATION else f"{trajectory} RMSE"
    evals = out / "eval.csv"
    if evals.exists():
        with open(evals, newline="") as f:
            er = list(csv.DictReader(f))
        if er:
            twin = ax[0].twinx()
            twin.plot([int(r["episode"]) for r in er], [float(r["rmse_mm"]) for r in er], "k.-", label=label)
            twin.set_ylabel(f"{label} [mm]")
    fig.suptitle(f"DDPG gain tuning of {cfg.get('env', {}).get('robot', 'default')} on {plant} (paper Figure 7)")
    fig.savefig(out / "training.png", dpi=100)
    return out / "training.png"
