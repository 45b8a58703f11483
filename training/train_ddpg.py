"""DRL-MTJ training: TorchRL DDPG sets the nine MTJ gains on the MuJoCo twin, with domain
randomization of tendon friction and joint damping.

    .venv/bin/python training/train_ddpg.py [--out runs/ddpg] [--seed 0] [--set group.key=value ...]
    .venv/bin/python training/train_ddpg.py --out runs/ddpg --resume      # continue a killed run
    .venv/bin/python training/train_ddpg.py --out runs/ddpg --resume --set collector.total_frames=200000
    .venv/bin/python training/train_ddpg.py --collector multiprocess --workers 4       # worker processes
    .venv/bin/python training/train_ddpg.py --collector ray --workers 8 [--ray-address ADDR]  # Ray actors

Collectors (``--collector``, config ``collector.backend``): ``local`` (the environment in this
process), ``multiprocess`` (``--workers`` TorchRL ``MultiSyncCollector`` processes on this
machine), ``ray`` (``--workers`` Ray actors through TorchRL's ``RayCollector``, i.e.
``Collector(..., backend="ray")``; a local Ray instance, or the cluster at ``--ray-address``;
needs the optional extra: ``pip install -e '.[ray]'``); ``auto`` (default): local for one
worker, multiprocess for more; ``async`` (one TorchRL ``MultiAsyncCollector`` worker process
that keeps collecting while this process updates: collection and learning overlap on the
two cores, the policy in the worker is the learner's as of its last weight push, a batch
behind at most, and runs are not bit-for-bit reproducible). The others are synchronous: each batch holds
``frames_per_batch / workers`` frames of every worker, the replay buffer and the updates stay
in this process, and the policy weights (with the exploration noise's annealed sigma) are
pushed to the workers after every batch. Worker ``i`` gets the environment and
torch seeds of TorchRL's ``set_seed`` chain from the run's seed, so a multiprocess and a Ray
run with the same seed and worker count on one machine log the same episodes and learn bit for
bit the same weights: both run every worker at one thread (``training.factories.worker_thread_vars``)
and the learner at ``threads`` (``LearnerMultiSyncCollector``); other thread counts round differently.

Writes into ``--out``: ``config.json``, ``log.csv`` and TensorBoard events (per episode:
return, steps, average discounted return and the critic's estimate at the start state),
``eval.csv`` (deterministic eq. 15, or ``eval.trajectory``, on the nominal twin, or on the
PCC plant for an actor trained there, every ``eval.every_episodes``; ``eval.trajectory=
"validation"``: the mean RMSE over ``eval.paths`` validation paths of the training path
generator, seed ``env.paths_seed + 1``, scored as the compliance baselines were
(``evaluate_validation``), the selection of ``actor_best.npz`` then never sees eq. 15 or 17,
which ``summary.json`` reports at the end as ``report_only_rmse_mm``; with ``eval.margin``
the baselines' margin cost instead: then ``eval.csv``'s ``rmse_mm`` and ``summary.json``'s
``eval_rmse_mm_*`` are that cost (``summary.json``: ``"eval_cost": "margin"``), ``max_mm`` the
worst nominal run, and the mean RMSE is in TensorBoard's ``eval/nominal_rmse_mm``),
``checkpoint.pt`` (networks, optimizers, replay buffer, RNG states, counters; every
``checkpoint.every_episodes`` and at the end), ``actor_best.npz`` (the best evaluated actor,
for ``tdcr_twin.control.drl.DRLGainTuner``, no torch needed) and ``training.png``.

Config values (``--set group.key=value``: JSON, or a bare string such as ``env.plant=pcc``;
``--config FILE.json``; a resumed run's ``config.json``; ``--seed``, ``--workers``) are checked
against ``SCHEMA`` (type and range of every key, e.g. ``ddpg.gamma`` in (0, 1),
``collector.total_frames`` an integer >= 1; an integral number such as ``1e5`` counts as an
integer) and the rules between keys (``ddpg.buffer_size >= ddpg.batch_size``,
``collector.total_frames`` a multiple of ``frames_per_batch``, ...) before anything is written.
Further ``env.KEY`` values are keyword arguments of the environment, which checks them.

Ctrl-C stops training: the workers are shut down, the checkpoint is written (a second Ctrl-C
waits for it), and ``--resume`` continues from there (while worker processes start, Ctrl-C is
ignored: they inherit that, so that it reaches this process only). ``--resume`` of a run that already has its
``collector.total_frames`` does nothing (a larger ``--set collector.total_frames`` trains on);
of a run interrupted in its final evaluation, it does that evaluation.

Exit status: 0 done (also: nothing left to do); 2 bad command line or config (one line
``train_ddpg.py: error: ...``, no run folder made); 130 interrupted by Ctrl-C (checkpoint
saved); 1 crashed (a traceback; the checkpoint is saved if the weights are finite).

Hyperparameters (the paper's table is not available; each value's source):

| key | value | source |
|---|---|---|
| ddpg.gamma | 0.95 | short episodes (about 80 steps); horizon 1/(1-gamma) = 20 steps = 1 s, the settling time of the loop |
| ddpg.tau | 0.005 | TorchRL and Stable-Baselines3 DDPG defaults (Lillicrap et al. used 0.001 with far longer runs) |
| ddpg.lr_actor / lr_critic | 1e-4 / 1e-3 | Lillicrap et al. 2015 |
| ddpg.batch_size | 64 | Lillicrap et al. 2015 |
| ddpg.buffer_size | 100000 | all of a 30-minute run fits |
| ddpg.updates_per_frame | 1 | one update per environment step, as in the issue's throughput target |
| ddpg.action_l2 | 0 | weight of the mean squared action mu(s) in the actor's loss: a pull towards the action 0, the baseline of a residual map |
| ddpg.twin_q / target_noise | false / 0 | TD3's (Fujimoto et al. 2018) clipped double Q and target-action noise, against the critic's overestimation (the first actors' critic estimated Q(s0, a0) 2-4 times too high) |
| ddpg.actor_delay_frames | 0 | frames in which only the critic learns (``configs/ddpg_compliance.json``: 5000): an actor moved by an untrained critic leaves the baseline's stable region at once |
| ddpg.update | direct | `training.factories.DirectDDPG`: TorchRL's DDPGLoss maths written on the modules (tested equal), 3x faster; `torchrl` runs DDPGLoss itself |
| exploration | Gaussian, sigma 0.3 -> 0.05 over the first 60 % of frames | TorchRL default kind; sigma in action units of [-1, 1] |
| collector.init_random_frames | 2000 | fill the buffer before the first update (about 25 episodes) |
| collector.workers | 1 | environment workers (processes or Ray actors); one worker and the learner fill 2 cores |
| collector.backend | auto | local for one worker, multiprocess (TorchRL MultiSyncCollector) for more; ray on request |
| env | randomize friction/damping (configs/randomization.toml ranges), plant twin | issue 5 |
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import csv
import json
import logging
import math
import operator
import os
import random
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")
ROOT = Path(__file__).resolve().parents[1]

BACKENDS = ("auto", "local", "multiprocess", "async", "ray")
VALIDATION = "validation"  # eval.trajectory: the validation paths of the training path generator

DEFAULT_CONFIG = {
    "seed": 0,
    "env": {"robot": "default", "plant": "twin", "randomize": True, "n_moves": 2},
    "ddpg": {"gamma": 0.95, "tau": 0.005, "lr_actor": 1e-4, "lr_critic": 1e-3, "batch_size": 64,
             "buffer_size": 100_000, "updates_per_frame": 1, "update": "direct", "actor_delay_frames": 0,
             "action_l2": 0.0, "twin_q": False, "target_noise": 0.0},
    "exploration": {"kind": "gaussian", "sigma_init": 0.3, "sigma_end": 0.05, "annealing_fraction": 0.6},
    "collector": {"total_frames": 30_000, "frames_per_batch": 200, "init_random_frames": 2000, "workers": 1,
                  "backend": "auto", "ray_address": None, "ray_cpus_per_worker": 1},
    "eval": {"every_episodes": 50, "duration_s": None, "trajectory": "eq15", "paths": 6, "margin": False},
    "checkpoint": {"every_episodes": 50},
    "threads": 1,
}


class ConfigError(SystemExit):
    """A config value or option that is not allowed, and why (``str(exc)``). A SystemExit, so
    that a script calling ``apply_overrides`` stops with the message; ``main`` prints it as
    argparse prints its errors and exits with argparse's status, 2."""


def in_interval(x: float, interval: str) -> bool:
    """Whether ``x`` lies in an interval written as in maths: ``"> 0"``, ``">= 1"``, ``"(0, 1]"``."""
    if interval[0] in "<>":
        op, bound = interval.split()
        return {">": operator.gt, ">=": operator.ge, "<": operator.lt, "<=": operator.le}[op](x, float(bound))
    low, high = (float(b) for b in interval[1:-1].split(","))
    return (low < x if interval[0] == "(" else low <= x) and (x < high if interval[-1] == ")" else x <= high)


@dataclass(frozen=True)
class Key:
    """The allowed values of one config key: ``kind`` int, float (any finite number), bool, str
    or dict (a JSON object); an ``interval`` (``in_interval``) or ``choices``; null too if
    ``optional``; ``check(value)`` returns what else is wrong with a value, or None."""

    kind: type
    interval: str = ""
    choices: tuple = ()
    optional: bool = False
    check: Callable[[object], str | None] | None = None

    def describe(self) -> str:
        if self.choices:
            text = "one of " + ", ".join(repr(c) for c in self.choices)
        else:
            text = {int: "an integer", float: "a number", bool: "true or false", str: "a string",
                    dict: "a JSON object"}[self.kind]
            if self.interval:
                text += (" " if self.interval[0] in "<>" else " in ") + self.interval
        return f"null or {text}" if self.optional else text

    def __call__(self, value):
        """``value`` if it is allowed (an integral number as an int: ``1e5`` is 100000), else
        ValueError saying what was expected."""
        if value is None and self.optional:
            return None
        number = isinstance(value, (int, float)) and not isinstance(value, bool)
        if self.kind is int and number and math.isfinite(value) and value == int(value):
            value = int(value)
        elif not (self.kind is float and number and math.isfinite(value)) and not (
                self.kind not in (int, float) and isinstance(value, self.kind)):
            raise ValueError(f"expected {self.describe()}, got {value!r}")
        if (self.choices and value not in self.choices) or (self.interval and not in_interval(value, self.interval)):
            raise ValueError(f"expected {self.describe()}, got {value!r}")
        problem = self.check(value) if self.check else None
        if problem:
            raise ValueError(problem)
        return value


def _problem(call, errors=(ValueError,)) -> str | None:
    """None if ``call()`` succeeds, else the message of the error it raised."""
    try:
        call()
    except errors as exc:
        return str(exc)
    return None


def robot_problem(name: str) -> str | None:
    """None if ``name`` is a robot preset or a valid robot TOML file, else what is wrong."""
    from tdcr_twin.robot import load

    return _problem(lambda: load(name))


def trajectory_problem(name: str) -> str | None:
    """None if ``name`` is ``validation``, a built-in path (eq15, eq17) or a valid CSV of
    t,x,y,z, else why not."""
    from tdcr_twin.trajectories import load as load_trajectory

    return None if name == VALIDATION else _problem(lambda: load_trajectory(name))


def ranges_problem(ranges: dict) -> str | None:
    """None if ``ranges`` are valid ``RandomizationRanges`` fields with [low, high] pairs."""
    from tdcr_twin.twin import RandomizationRanges

    return _problem(lambda: RandomizationRanges.from_dict(ranges), (TypeError, ValueError))


# The allowed values of every config key (``--set``, ``--config`` files, a resumed run's
# config.json: ``validate_config``). ``env`` may hold further keyword arguments of the
# gain-tuning environment (``ENV_PASSED_ON``); the environment checks those itself.
SCHEMA = {
    "seed": Key(int, "[0, 4294967295]"),  # NumPy's seed range
    "env": {"robot": Key(str, check=robot_problem), "plant": Key(str, choices=("twin", "pcc", "mixed")),
            "randomize": Key(bool), "n_moves": Key(int, ">= 1"),
            "ranges": Key(dict, optional=True, check=ranges_problem)},  # null: configs/randomization.toml
    "ddpg": {"gamma": Key(float, "(0, 1)"), "tau": Key(float, "(0, 1]"), "lr_actor": Key(float, "> 0"),
             "lr_critic": Key(float, "> 0"), "batch_size": Key(int, ">= 1"), "buffer_size": Key(int, ">= 1"),
             "updates_per_frame": Key(float, "> 0"), "update": Key(str, choices=("direct", "torchrl")),
             "actor_delay_frames": Key(int, ">= 0"), "action_l2": Key(float, ">= 0"),
             "twin_q": Key(bool), "target_noise": Key(float, ">= 0")},
    "exploration": {"kind": Key(str, choices=("gaussian", "ou")), "sigma_init": Key(float, ">= 0"),
                    "sigma_end": Key(float, ">= 0"), "annealing_fraction": Key(float, "[0, 1]")},
    "collector": {"total_frames": Key(int, ">= 1"), "frames_per_batch": Key(int, ">= 1"),
                  "init_random_frames": Key(int, ">= 0"), "workers": Key(int, ">= 1"),
                  "backend": Key(str, choices=BACKENDS), "ray_address": Key(str, optional=True),
                  "ray_cpus_per_worker": Key(float, ">= 0")},
    "eval": {"every_episodes": Key(int, ">= 1"), "duration_s": Key(float, "> 0", optional=True),
             "trajectory": Key(str, check=trajectory_problem), "paths": Key(int, ">= 1"), "margin": Key(bool)},
    "checkpoint": {"every_episodes": Key(int, ">= 1")},
    "threads": Key(int, ">= 1"),
}
# Cross-key rules (validate_config): ddpg.buffer_size >= ddpg.batch_size; exploration.sigma_end
# <= sigma_init (> 0 for "ou"); collector.total_frames a multiple of frames_per_batch; and the
# collector's (resolve_backend): frames_per_batch a multiple of workers for process and Ray
# workers, one worker for "local", ray_address only for "ray", Ray installed for "ray".


def env_passed_on() -> list[str]:
    """ENV_PASSED_ON: the gain-tuning environment's keyword arguments that a JSON config may set
    beyond SCHEMA["env"] (not ``mtj_params``, an object, nor ``render_mode``)."""
    import inspect

    from tdcr_twin.envs.gain_tuning import MTJGainTuningEnv

    return [k for k in inspect.signature(MTJGainTuningEnv).parameters
            if k not in SCHEMA["env"] and k not in ("mtj_params", "render_mode")]


def parse_value(text: str):
    """A ``--set`` value: JSON (``400``, ``1e-4``, ``true``, ``null``, ``"pcc"``, ``[0, 2]``) or, if
    it is not JSON, the text itself (``pcc``)."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def set_key(cfg: dict, key: str, value) -> None:
    """``cfg[group][name] = value`` for ``key`` ``"group.name"`` (or ``"name"``), checked against
    SCHEMA; ConfigError ``"KEY: ..."`` for an unknown key or a value not allowed."""
    *groups, last = key.split(".")
    spec, node = SCHEMA, cfg
    for g in groups:
        if not isinstance(spec, dict) or not isinstance(spec.get(g), dict):
            groups_known = sorted(k for k in SCHEMA if isinstance(SCHEMA[k], dict))
            raise ConfigError(f"{key}: no config group {g!r} (groups: {groups_known})")
        spec, node = spec[g], node.setdefault(g, {})
    if isinstance(spec.get(last), dict):
        raise ConfigError(f"{key}: {last!r} is a group of keys: set them one by one ({key}.KEY=value)")
    if last in spec:
        try:
            node[last] = spec[last](value)
        except ValueError as exc:
            raise ConfigError(f"{key}: {exc}") from None
    elif groups == ["env"] and last in env_passed_on():
        node[last] = value  # the environment checks it (validate_config)
    else:
        known = sorted([*spec, *(env_passed_on() if groups == ["env"] else [])])
        raise ConfigError(f"{key}: unknown key {last!r} (keys: {', '.join(known)})")


def apply_overrides(cfg: dict, overrides: list[str]) -> dict:
    """A copy of ``cfg`` with ``group.key=value`` items (``parse_value``) set, each value checked
    (``set_key``); ConfigError ``"--set KEY: ..."`` on the first bad one."""
    cfg = copy.deepcopy(cfg)
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep:
            raise ConfigError(f"--set needs group.key=value, got {item!r}")
        try:
            set_key(cfg, key, parse_value(value))
        except ConfigError as exc:
            raise ConfigError(f"--set {exc}") from None
    return cfg


def merge_config(cfg: dict, data: dict, source: str) -> dict:
    """A copy of ``cfg`` with the values of ``data`` (a JSON config: groups of keys) set and
    checked; ConfigError ``"SOURCE: KEY: ..."``."""
    cfg = copy.deepcopy(cfg)
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a JSON object of config groups, got {type(data).__name__}")
    try:
        for k, v in data.items():
            if isinstance(SCHEMA.get(k), dict):
                if not isinstance(v, dict):
                    raise ConfigError(f"{k}: expected a JSON object (a config group), got {v!r}")
                for name, value in v.items():
                    set_key(cfg, f"{k}.{name}", value)
            else:
                set_key(cfg, k, v)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    return cfg


def validate_config(cfg: dict) -> dict:
    """A checked copy of a whole config: every key of DEFAULT_CONFIG present, every value allowed
    (SCHEMA; integral numbers as ints), the cross-key rules below SCHEMA, and further ``env`` keys
    checked by building the environment once. ConfigError says what is wrong."""
    new = merge_config({}, cfg, "config")
    for group, keys in DEFAULT_CONFIG.items():
        for k in keys if isinstance(keys, dict) else [None]:
            if (group not in new) or (k is not None and k not in new[group]):
                raise ConfigError(f"config: {group if k is None else f'{group}.{k}'} is missing")
    d, e, c = new["ddpg"], new["exploration"], new["collector"]
    if d["buffer_size"] < d["batch_size"]:
        raise ConfigError(f"ddpg.buffer_size ({d['buffer_size']}) must be >= ddpg.batch_size ({d['batch_size']}): "
                          "batches are drawn from the buffer")
    if e["sigma_end"] > e["sigma_init"]:
        raise ConfigError(f"exploration.sigma_end ({e['sigma_end']}) must be <= exploration.sigma_init "
                          f"({e['sigma_init']}): the noise anneals from sigma_init down to sigma_end")
    if e["kind"] == "ou" and e["sigma_init"] == 0:
        raise ConfigError("exploration.sigma_init must be > 0 for kind 'ou' (its noise is annealed by the factor "
                          "sigma_end / sigma_init)")
    if c["total_frames"] % c["frames_per_batch"]:
        raise ConfigError(f"collector.total_frames ({c['total_frames']}) must be a multiple of "
                          f"collector.frames_per_batch ({c['frames_per_batch']}): the collector gathers whole batches")
    if new["eval"]["margin"] and new["eval"]["trajectory"] != VALIDATION:
        raise ConfigError(f"eval.margin needs eval.trajectory={VALIDATION!r} (the margin cost is the validation "
                          f"paths'), got {new['eval']['trajectory']!r}")
    try:
        check_backend(c)
    except ConfigError:
        raise
    except SystemExit as exc:
        raise ConfigError(str(exc.code)) from None
    if any(k not in SCHEMA["env"] for k in new["env"]):
        check_env(new["env"])
    return new


def check_env(env_cfg: dict) -> None:
    """Build the gain-tuning environment from ``env_cfg`` once: its constructor checks the
    keyword arguments that SCHEMA does not know. ConfigError ``"env: ..."`` with its message."""
    from tdcr_twin.envs.gain_tuning import MTJGainTuningEnv
    from training.factories import env_arguments

    try:
        MTJGainTuningEnv(**env_arguments(env_cfg)).close()
    except (TypeError, ValueError, IndexError) as exc:
        given = ", ".join(f"env.{k}={json.dumps(v)}" for k, v in env_cfg.items() if k not in SCHEMA["env"])
        raise ConfigError(f"env: the environment refuses {given}: {exc}") from None


def check_out(out: Path) -> None:
    """``--out`` is a folder or can be made one: ConfigError if it, or a folder above it, is a file."""
    for p in (out, *out.parents):
        if p.exists():
            if not p.is_dir():
                raise ConfigError(f"--out {out}: {'it' if p == out else p} is a file, not a folder")
            return


def read_json(path: Path, option: str):
    try:
        return json.loads(path.read_text())
    except OSError as exc:
        raise ConfigError(f"{option}: cannot read {path}: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{option}: {path} is not JSON: {exc}") from None


@contextlib.contextmanager
def ctrl_c_held(note: str):
    """Hold Ctrl-C (SIGINT) back while the block runs (the checkpoint is written, the workers
    shut down): a Ctrl-C meanwhile prints ``note``, and KeyboardInterrupt is raised when the
    block is done. Outside the main thread, inside another such block or with SIGINT ignored
    the block runs as it is."""
    current = signal.getsignal(signal.SIGINT)
    if (threading.current_thread() is not threading.main_thread() or current is signal.SIG_IGN
            or getattr(current, "holds_ctrl_c", False)):
        yield
        return
    caught = []

    def hold(signum, frame):
        caught.append(signum)
        print(note, file=sys.stderr, flush=True)

    hold.holds_ctrl_c = True
    signal.signal(signal.SIGINT, hold)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, current if current is not None else signal.default_int_handler)
    if caught:
        raise KeyboardInterrupt


@contextlib.contextmanager
def ctrl_c_ignored():
    """Ignore Ctrl-C (SIGINT) while the block runs. Processes started in it inherit that: a
    Ctrl-C at the terminal (sent to the whole process group) then reaches this process only,
    which stops them, instead of interrupting them with tracebacks of their own (worker
    processes import torch for seconds before TorchRL catches it). Main thread only."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    current = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, current if current is not None else signal.default_int_handler)


def rng_states() -> dict:
    import numpy as np
    import torch

    return {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}


def set_rng_states(states: dict) -> None:
    import numpy as np
    import torch

    random.setstate(states["python"])
    np.random.set_state(states["numpy"])
    torch.set_rng_state(states["torch"])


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


def export_actor(actor, env_config: dict, path: Path, provenance: dict) -> Path:
    """The actor's linear layers and the environment's mappings, for DRLGainTuner."""
    import torch

    from tdcr_twin.control.drl import save_actor

    layers = [m for m in actor.modules() if isinstance(m, torch.nn.Linear)]
    weights = [(m.weight.detach().cpu().numpy(), m.bias.detach().cpu().numpy()) for m in layers]
    return save_actor(path, weights, {**env_config, **provenance})


def actor_params(tuner):
    """The MTJ parameters an exported actor's gains are for: its config's law as the baselines
    run it."""
    from tdcr_twin.control.baselines import baseline_params, compliance_params

    return compliance_params() if tuner.law == "compliance" else baseline_params()


def actor_plant(tuner, robot):
    """The nominal plant of an exported actor: the PCC plant for one trained on it, else the twin."""
    from tdcr_twin.plants import PCCPlant, TwinPlant

    dt = actor_params(tuner).dt_s
    return PCCPlant(robot, dt_s=dt) if tuner.config.get("plant") == "pcc" else TwinPlant(robot, dt_s=dt)


def evaluate_path(actor_file: Path, robot_name: str, duration_s=None, trajectory: str = "eq15") -> dict:
    """Deterministic tracking of ``trajectory`` (eq15, eq17 or a CSV file of t,x,y,z) with the
    exported actor (the NumPy path that the demo and the hardware run), on the nominal twin, or
    on the PCC plant for an actor trained there."""
    from tdcr_twin.control import MTJController
    from tdcr_twin.control.drl import DRLGainTuner
    from tdcr_twin.evaluation import track
    from tdcr_twin.robot import load
    from tdcr_twin.trajectories import load as load_trajectory

    robot = load(robot_name)
    traj = load_trajectory(trajectory)
    tuner = DRLGainTuner.load(actor_file)
    res = track(MTJController(robot, actor_params(tuner)), tuner, actor_plant(tuner, robot), traj, duration_s=duration_s)
    return res.metrics


_VALIDATION_SETS: dict = {}


def evaluate_validation(actor_file: Path, robot_name: str, n_paths: int, seed: int, margin: bool = False) -> dict:
    """The exported actor's mean RMSE over the validation paths of the training path generator
    (``benchmark.training_paths`` with ``seed``, redrawn up to 30 times as the environment's
    pool is, so that more than six can be drawn; the environment trains on ``seed - 1``'s) on
    its plant: the PCC plant, or the nominal twin and one randomized twin of ``seed``
    (``tune_compliance.PlantSet``), a failed run costing ``tune_compliance.FAILURE_COST_M``:
    the compliance baselines' validation cost, so the two compare. ``margin``: ``mean_m`` is
    the baselines' margin cost instead (``tune_compliance.candidate_cost``: the worse of that
    and the first two paths with every gain x1.5), ``nominal_m`` the mean RMSE."""
    import numpy as np

    from tdcr_twin.benchmark import training_paths
    from tdcr_twin.control import ScaledGains
    from tdcr_twin.control.drl import DRLGainTuner
    from tdcr_twin.robot import load
    from training.tune_compliance import PlantSet, margin_cost, run_cost

    robot = load(robot_name)
    tuner = DRLGainTuner.load(actor_file)
    plant = "pcc" if tuner.config.get("plant") == "pcc" else "twin"
    key = (robot_name, n_paths, seed, plant)
    if key not in _VALIDATION_SETS:  # paths and twins made once per run, not at every evaluation
        _VALIDATION_SETS[key] = (training_paths(robot, np.random.default_rng(seed), n_paths, attempts=30),
                                 PlantSet(robot, plant, 1, seed))
    paths, plants = _VALIDATION_SETS[key]
    params = actor_params(tuner)
    costs = [run_cost(robot, params, tuner, p, traj) for traj in paths for p in plants.plants(params.dt_s)]
    out = {"mean_m": sum(costs) / len(costs), "max_m": max(costs), "runs": len(costs), "nominal_m": sum(costs) / len(costs)}
    if margin:  # tune_compliance.candidate_cost, from the nominal runs above and the x1.5 ones
        out["margin_m"] = margin_cost(robot, params, lambda k: ScaledGains(tuner, k), plants, paths)
        out["mean_m"] = max(out["nominal_m"], out["margin_m"])
    return out


RAY_MISSING = ("Ray is not installed; it is an optional extra of tdcr-twin: pip install -e '.[ray]' "
               "(make install includes it)")


def require_ray():
    """The ``ray`` module, or an ImportError that names the optional extra to install."""
    try:
        import ray
    except ImportError as exc:
        raise ImportError(RAY_MISSING) from exc
    return ray


def ray_worker_env() -> dict:
    """Ray ``runtime_env`` of the workers: the project root on the import path (``training`` is
    not an installed package), one BLAS/OpenMP thread (``training.factories.worker_thread_vars``,
    as the process workers get), and the driver's MuJoCo GL back end.
    Local workers inherit the driver's environment, workers on other nodes of a cluster do not."""
    from training.factories import worker_thread_vars

    pythonpath = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
    env = {"PYTHONPATH": pythonpath, **worker_thread_vars(), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    env["PYOPENGL_PLATFORM"] = os.environ.get("PYOPENGL_PLATFORM", env["MUJOCO_GL"])
    return {"env_vars": env}


def connect_ray(address: str | None, min_cpus: int = 1) -> bool:
    """Join the Ray cluster at ``address`` (``"auto"``, ``"HOST:6379"``, ``"ray://HOST:10001"``) or,
    without one, start a local instance with at least ``min_cpus`` logical CPUs (more workers
    than cores are scheduled, they share the cores). Nothing happens if Ray is already
    initialized in this process. Returns whether this call started the connection (then the
    caller shuts it down)."""
    ray = require_ray()
    if ray.is_initialized():
        return False
    kwargs = {"runtime_env": ray_worker_env(), "include_dashboard": False}
    if address:
        ray.init(address=address, **kwargs)
    else:
        ray.init(num_cpus=max(os.cpu_count() or 1, int(min_cpus)), **kwargs)
    return True


def resolve_backend(cc: dict) -> tuple[str, int]:
    """(backend, workers) from the collector config, checked."""
    backend, workers = cc.get("backend", "auto"), int(cc.get("workers", 1))
    if backend not in BACKENDS:
        raise SystemExit(f"collector.backend must be one of {list(BACKENDS)}, got {backend!r}")
    if workers < 1:
        raise SystemExit(f"collector.workers must be >= 1, got {workers}")
    if backend == "auto":
        backend = "local" if workers == 1 else "multiprocess"
    if cc.get("ray_address") and backend != "ray":
        raise SystemExit(f"--ray-address is for --collector ray (the collector is {backend})")
    if backend == "async" and workers != 1:
        raise SystemExit(f"--collector async runs one worker process beside the learner, not {workers}")
    if backend == "local" and workers != 1:
        raise SystemExit(f"--collector local runs one environment in this process; for {workers} workers "
                         "use --collector multiprocess or ray")
    if backend != "local" and int(cc["frames_per_batch"]) % workers:
        raise SystemExit(f"collector.frames_per_batch ({cc['frames_per_batch']}) must be a multiple of the "
                         f"number of workers ({workers}): every worker collects an equal share of each batch")
    return backend, workers


def check_backend(cc: dict) -> tuple[str, int]:
    """``resolve_backend``, and for Ray the import check: a SystemExit that names the extra."""
    backend, workers = resolve_backend(cc)
    if backend == "ray":
        try:
            require_ray()
        except ImportError as exc:
            raise SystemExit(f"--collector ray: {exc}") from exc
    return backend, workers


def make_collector(cfg: dict, policy, *, total_frames: int, random_frames: int, seed: int, env=None):
    """The collector of ``cfg["collector"]`` (see the module docstring) over ``total_frames``,
    the first ``random_frames`` of them (over all workers) with random actions. ``local`` steps
    ``env`` (made here if None) in this process; the others build their environments in the
    workers from ``cfg["env"]`` and seed them, and their torch generators, from ``seed``.
    A Ray collector needs Ray initialized (``connect_ray``)."""
    import functools

    from torchrl.collectors import Collector
    from torchrl.envs.utils import ExplorationType

    from training.factories import (LearnerMultiAsyncCollector, LearnerMultiSyncCollector, WorkerCollector, make_env,
                                    worker_thread_vars)

    cc = cfg["collector"]
    backend, workers = resolve_backend(cc)
    common = {"frames_per_batch": int(cc["frames_per_batch"]), "total_frames": total_frames,
              "exploration_type": ExplorationType.RANDOM}
    if backend == "local":
        env = make_env(cfg["env"], seed=seed) if env is None else env
        return Collector(env, policy, init_random_frames=random_frames, **common)
    env_fns = [functools.partial(make_env, cfg["env"]) for _ in range(workers)]
    if backend in ("multiprocess", "async"):
        # Each process worker counts init_random_frames over its own frames: give it its share.
        # The workers start (in the constructor) with the thread variables a Ray actor gets, not
        # this process's: NumPy's BLAS pool in them is sized by these and never resized.
        saved = {var: os.environ.get(var) for var in worker_thread_vars()}
        os.environ.update(worker_thread_vars())
        cls = LearnerMultiSyncCollector if backend == "multiprocess" else LearnerMultiAsyncCollector
        try:
            collector = cls(env_fns, policy, init_random_frames=random_frames // workers,
                            collector_class=WorkerCollector, **common)
        finally:
            for var, value in saved.items():
                if value is None:
                    os.environ.pop(var, None)
                else:
                    os.environ[var] = value
    else:
        require_ray()
        # RayCollector divides init_random_frames between its workers itself.
        collector = Collector(env_fns, policy, backend="ray", sync=True, init_random_frames=random_frames,
                              backend_options={"collector_class": WorkerCollector, "remote_configs": {
                                  "num_cpus": float(cc.get("ray_cpus_per_worker", 1)),
                                  "runtime_env": ray_worker_env()}}, **common)
    collector.set_seed(seed)
    if backend == "ray":  # as MultiSyncCollector.set_seed does: the first episodes from the seeded environments
        collector.map_fn("reset")
    collector.update_policy_weights_()  # the learner's weights, before the first batch
    return collector


def plot_training(out: Path) -> Path | None:
    import numpy as np

    from tdcr_twin.plots import subplots

    rows = list(csv.DictReader(open(out / "log.csv")))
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
        er = list(csv.DictReader(open(evals)))
        if er:
            twin = ax[0].twinx()
            twin.plot([int(r["episode"]) for r in er], [float(r["rmse_mm"]) for r in er], "k.-", label=label)
            twin.set_ylabel(f"{label} [mm]")
    fig.suptitle(f"DDPG gain tuning of {cfg.get('env', {}).get('robot', 'default')} on {plant} (paper Figure 7)")
    fig.savefig(out / "training.png", dpi=100)
    return out / "training.png"


def configure(args: argparse.Namespace) -> dict:
    """The run's config from the command line (a resumed run's: its config.json, then ``--set``
    and the collector options), every value checked (``validate_config``). Nothing is written:
    a ConfigError leaves no run folder behind."""
    out = Path(args.out)
    check_out(out)
    cli = {k: v for k, v in (("backend", args.collector), ("ray_address", args.ray_address)) if v is not None}
    if args.workers is not None:
        try:
            cli["workers"] = SCHEMA["collector"]["workers"](args.workers)
        except ValueError as exc:
            raise ConfigError(f"--workers: {exc}") from None
    if args.resume:
        for option, given in (("--seed", args.seed is not None), ("--config", args.config)):
            if given:
                raise ConfigError(f"{option}: a resumed run keeps its config.json (and seed); change values with --set")
        if not (out / "checkpoint.pt").exists():
            raise ConfigError(f"--resume: no checkpoint at {out / 'checkpoint.pt'}")
        cfg = merge_config(DEFAULT_CONFIG, read_json(out / "config.json", "--resume"), str(out / "config.json"))
    else:
        cfg = copy.deepcopy(DEFAULT_CONFIG)
        if args.config:
            cfg = merge_config(cfg, read_json(Path(args.config), "--config"), f"--config {args.config}")
    cfg = apply_overrides(cfg, args.set)  # on --resume e.g. more frames
    if args.seed is not None:
        try:
            cfg["seed"] = SCHEMA["seed"](args.seed)
        except ValueError as exc:
            raise ConfigError(f"--seed: {exc}") from None
    cfg["collector"].update(cli)  # on --resume e.g. another collector
    return validate_config(cfg)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="train_ddpg.py", description=__doc__.split("\n\n")[0],
                                 epilog=__doc__[__doc__.index("Config values"):__doc__.index("Hyperparameters")],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="runs/ddpg", help="run folder")
    ap.add_argument("--seed", type=int, help="seed (default: the config's)")
    ap.add_argument("--config", help="JSON file with config groups to merge")
    ap.add_argument("--set", action="append", default=[], metavar="group.key=value", help="override a config value")
    ap.add_argument("--resume", action="store_true", help="continue from --out/checkpoint.pt")
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--collector", choices=BACKENDS, help="where experience is gathered (collector.backend)")
    ap.add_argument("--workers", type=int, help="environment workers (collector.workers)")
    ap.add_argument("--ray-address", help="Ray cluster to join (collector.ray_address; default: a local instance)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    saved = {}  # "frames": the frame count of the checkpoint on disk (train keeps it up to date)
    try:
        try:
            cfg = configure(args)
        except ConfigError as exc:
            print(f"{ap.prog}: error: {exc}", file=sys.stderr)
            exc.code = 2  # argparse's status for bad input; str(exc) stays the message
            raise
        out.mkdir(parents=True, exist_ok=True)
        (out / "config.json").write_text(json.dumps(cfg, indent=2))
        if not args.resume:
            (out / "command.txt").write_text("python training/train_ddpg.py " + " ".join(
                argv if argv is not None else sys.argv[1:]) + "\n")
        return train(cfg, out, resume=args.resume, progress=not args.no_progress, saved=saved)
    except KeyboardInterrupt:
        hint = f"continue with --resume (python training/train_ddpg.py --out {out} --resume)"
        if "frames" in saved:
            print(f"interrupted at {saved['frames']} frames, checkpoint saved, {hint}", file=sys.stderr)
        elif args.resume:
            print(f"interrupted before training resumed: the checkpoint is as it was, {hint}", file=sys.stderr)
        else:
            print("interrupted before the first checkpoint: nothing to resume, run the command again", file=sys.stderr)
        return 130  # 128 + SIGINT, as a shell reports a process ended by Ctrl-C


def train(cfg: dict, out: Path, *, resume: bool, progress: bool, saved: dict) -> int:
    """Train with the checked ``cfg`` into ``out`` (``resume``: from its checkpoint.pt). Keeps
    ``saved["frames"]`` at the frame count of the checkpoint on disk. Returns 0 when done."""
    ckpt_path = out / "checkpoint.pt"
    backend, workers = resolve_backend(cfg["collector"])

    import numpy as np
    import torch
    from tqdm import tqdm

    torch.set_num_threads(int(cfg["threads"]))  # the learner's; every worker sets its own (WorkerCollector)
    logging.getLogger("torchrl").setLevel(logging.WARNING)  # its INFO lines (storage set-up) are not ours
    from torchrl.record.loggers import TensorboardLogger

    from training.factories import actor_config, make_env, make_exploration, make_networks, make_replay_buffer, make_updater

    seed = int(cfg["seed"])
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    env = make_env(cfg["env"], seed=seed)
    actor, critic = make_networks(env)
    cc, dc, ec = cfg["collector"], cfg["ddpg"], cfg["exploration"]
    total = int(cc["total_frames"])
    annealing = max(1, int(ec["annealing_fraction"] * total))  # annealing_fraction 0: sigma_end from the first frame
    explore, noise = make_exploration(actor, env, {**ec, "annealing_frames": annealing})
    updater = make_updater(actor, critic, dc)
    rb = make_replay_buffer(int(dc["buffer_size"]), int(dc["batch_size"]))
    state = {"frames": 0, "episodes": 0, "updates": 0, "best_rmse_mm": float("inf"), "wall_s": 0.0}

    if resume:
        ck = torch.load(ckpt_path, weights_only=False)
        updater.load_state_dict(ck["updater"])
        noise.load_state_dict(ck["noise"])
        rb.load_state_dict(ck["replay_buffer"])
        set_rng_states(ck["rng"])
        state = ck["state"]
        saved["frames"] = state["frames"]
        env.set_seed(seed + 1000 * (state["episodes"] + 1))  # fresh episodes, not the first ones again
        for name in ("log.csv", "eval.csv"):  # rows written after the checkpoint (a killed run) go
            trim_log(out / name, state["episodes"])
        print(f"resumed at {state['frames']} frames, {state['episodes']} episodes, {state['updates']} updates",
              file=sys.stderr)

    remaining = total - state["frames"]
    if remaining <= 0 and finished(out, state["frames"]):
        print(f"nothing left to do: the run has its collector.total_frames ({total}); set a larger one with --set "
              "collector.total_frames=N to train on", file=sys.stderr)
        return 0  # the run is complete, as asked
    random_frames = max(0, int(cc["init_random_frames"]) - state["frames"])
    tb = TensorboardLogger(exp_name="ddpg", log_dir=str(out / "tensorboard"))
    log_new = not (out / "log.csv").exists()
    log_f = open(out / "log.csv", "a", newline="")
    log = csv.writer(log_f)
    if log_new:
        log.writerow(["episode", "frames", "return", "steps", "discounted_return", "q_start", "wall_s"])
    eval_new = not (out / "eval.csv").exists()
    eval_f = open(out / "eval.csv", "a", newline="")
    ev = csv.writer(eval_f)
    if eval_new:
        ev.writerow(["episode", "frames", "rmse_mm", "rmse_x_mm", "rmse_y_mm", "rmse_z_mm", "max_mm"])
    env_config = actor_config(cfg["env"])  # for the exported actor
    gamma = float(dc["gamma"])

    def save_checkpoint():
        with ctrl_c_held("Ctrl-C: writing the checkpoint first"):
            torch.save({"updater": updater.state_dict(), "noise": noise.state_dict(),
                        "replay_buffer": rb.state_dict(), "rng": rng_states(), "state": state}, out / "checkpoint.tmp")
            os.replace(out / "checkpoint.tmp", ckpt_path)  # never a half-written checkpoint
            saved["frames"] = state["frames"]

    def evaluate():
        path = export_actor(actor, env_config, out / "actor_last.npz",
                            {"seed": seed, "episodes": state["episodes"], "frames": state["frames"]})
        if cfg["eval"]["trajectory"] == VALIDATION:  # the mean over the validation paths; no per-axis values
            v = evaluate_validation(path, cfg["env"]["robot"], cfg["eval"]["paths"],
                                    int(cfg["env"].get("paths_seed", 0)) + 1, margin=cfg["eval"].get("margin", False))
            tb.log_scalar("eval/nominal_rmse_mm", v["nominal_m"] * 1e3, step=state["frames"])
            r = {"norm": v["mean_m"] * 1e3, "x": float("nan"), "y": float("nan"), "z": float("nan")}
            m = {"max_error_m": v["max_m"]}
        else:
            m = evaluate_path(path, cfg["env"]["robot"], cfg["eval"]["duration_s"], cfg["eval"]["trajectory"])
            r = {k: v * 1e3 for k, v in m["rmse_m"].items()}
        ev.writerow([state["episodes"], state["frames"], r["norm"], r["x"], r["y"], r["z"], m["max_error_m"] * 1e3])
        eval_f.flush()
        tb.log_scalar("eval/rmse_mm", r["norm"], step=state["frames"])
        if r["norm"] < state["best_rmse_mm"]:
            state["best_rmse_mm"] = r["norm"]
            os.replace(path, out / "actor_best.npz")
        return r["norm"]

    next_eval = (state["episodes"] // cfg["eval"]["every_episodes"] + 1) * cfg["eval"]["every_episodes"]
    next_ckpt = (state["episodes"] // cfg["checkpoint"]["every_episodes"] + 1) * cfg["checkpoint"]["every_episodes"]
    bar = tqdm(total=total, initial=state["frames"], unit="frame", disable=not progress, file=sys.stderr)
    t0 = time.perf_counter() - state["wall_s"]
    last_eval = float("nan")
    pending = {}  # per worker row: the rewards of the episode under way and its first transition
    collector, started_ray, interrupted = None, False, False
    try:
        # The learner and the replay buffer stay here; worker environments (if any) are seeded from
        # the episode count, so that a resumed run draws fresh episodes. No collector if only the
        # end of the run is missing (interrupted in its final evaluation).
        if remaining > 0:
            started_ray = connect_ray(cc.get("ray_address"), min_cpus=workers) if backend == "ray" else False
            # Worker processes start with Ctrl-C ignored: it reaches the learner only, which stops them.
            if backend in ("multiprocess", "async"):
                print(f"starting {workers} worker processes (Ctrl-C is ignored until they run)", file=sys.stderr)
            with ctrl_c_ignored() if backend in ("multiprocess", "async") else contextlib.nullcontext():
                collector = make_collector(cfg, explore, total_frames=remaining, random_frames=random_frames,
                                           seed=seed + 1000 * (state["episodes"] + 1), env=env)
            t0 = time.perf_counter() - state["wall_s"]  # training time: from here
        for batch in collector if collector is not None else ():
            n = batch.numel()
            rb.extend(batch.reshape(-1))
            state["frames"] += n
            bar.update(n)
            noise.step(n)
            # Episodes that ended in this batch: return, steps, discounted return and the critic's
            # Q at their first transition (episodes span batches: each worker's row is carried on).
            rows = batch.reshape(-1, batch.shape[-1]) if batch.ndim > 1 else batch.unsqueeze(0)
            for r in range(rows.shape[0]):
                row = rows[r]
                done, rewards = row["next", "done"].reshape(-1), row["next", "reward"].reshape(-1)
                init = row["is_init"].reshape(-1)
                for t in range(row.shape[0]):
                    if bool(init[t]) or r not in pending:
                        pending[r] = {"rewards": [], "td0": row[t:t + 1].clone() if bool(init[t]) else None}
                    pending[r]["rewards"].append(float(rewards[t]))
                    if not bool(done[t]):
                        continue
                    ep = pending.pop(r)
                    disc, q0 = float("nan"), float("nan")
                    if ep["td0"] is not None:  # seen from its first step
                        disc = float(sum(gamma**i * x for i, x in enumerate(ep["rewards"])))
                        with torch.no_grad():
                            q0 = float(critic(ep["td0"])["state_action_value"].squeeze())
                    state["episodes"] += 1
                    ret = float(row["next", "episode_reward"].reshape(-1)[t])
                    steps = int(row["next", "step_count"].reshape(-1)[t])
                    log.writerow([state["episodes"], state["frames"], ret, steps, disc, q0,
                                  round(time.perf_counter() - t0, 2)])
                    tb.log_scalar("train/return", ret, step=state["frames"])
                    tb.log_scalar("train/steps", steps, step=state["frames"])
            log_f.flush()
            if state["frames"] > int(cc["init_random_frames"]) and len(rb) >= dc["batch_size"]:
                actor_too = state["frames"] > int(dc["actor_delay_frames"])  # the critic learns first
                for _ in range(int(dc["updates_per_frame"] * n)):
                    updater.update(rb.sample(), actor=actor_too)
                    state["updates"] += 1
            if backend != "local":
                # Every batch, updates or not: the annealed noise changes too. (Process workers on
                # this machine read the weights from shared memory and see changes at once; Ray
                # actors only what is pushed: pushing every round keeps the two the same.)
                collector.update_policy_weights_()
            if state["episodes"] >= next_eval:
                last_eval = evaluate()
                next_eval += cfg["eval"]["every_episodes"]
            if state["episodes"] >= next_ckpt:
                state["wall_s"] = time.perf_counter() - t0
                save_checkpoint()
                next_ckpt += cfg["checkpoint"]["every_episodes"]
            bar.set_postfix(episodes=state["episodes"], updates=state["updates"], eval_mm=f"{last_eval:.1f}")
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:  # also on Ctrl-C (a second one waits for this) or an error
        with ctrl_c_held("Ctrl-C: stopping the workers and writing the checkpoint first"):
            bar.close()
            if collector is not None:
                # Interrupted, process workers may wait on a batch that is never read: terminate
                # them after 3 s rather than TorchRL's 10.
                collector.shutdown(timeout=3.0 if interrupted else None)
            if started_ray:
                require_ray().shutdown()
            state["wall_s"] = time.perf_counter() - t0
            finite = all(bool(torch.isfinite(q).all()) for q in list(actor.parameters()) + list(critic.parameters()))
            if finite:
                save_checkpoint()  # never over a good one with broken weights
            else:
                print("non-finite network weights: the last checkpoint is kept", file=sys.stderr)
            log_f.close()
    final = evaluate()
    eval_f.close()
    if finite:
        save_checkpoint()  # with the final evaluation's best actor
    plot_training(out)
    summary = {"episodes": state["episodes"], "frames": state["frames"], "updates": state["updates"],
               "wall_s": round(state["wall_s"], 1), "eval_trajectory": cfg["eval"].get("trajectory", "eq15"),
               "eval_cost": "margin" if cfg["eval"].get("margin") else "rmse",
               "eval_rmse_mm_last": final, "eval_rmse_mm_best": state["best_rmse_mm"]}
    if cfg["eval"]["trajectory"] == VALIDATION and (out / "actor_best.npz").exists():
        # reports only: the paper's paths with the actor chosen on the validation paths
        summary["report_only_rmse_mm"] = {
            name: round(evaluate_path(out / "actor_best.npz", cfg["env"]["robot"], None, name)["rmse_m"]["norm"] * 1e3, 3)
            for name in ("eq15", "eq17")}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    status = main()
    # Done: a late Ctrl-C must not break the interpreter's clean-up (Ray's and OpenGL's exit
    # handlers take a moment) with a traceback.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    raise SystemExit(status)
