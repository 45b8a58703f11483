"""The DDPG training's config: the defaults (``DEFAULT_CONFIG``), the allowed values of every key
(``SCHEMA``) and the rules between keys, the ``--set group.key=value`` / ``--config FILE`` /
resumed ``config.json`` merges that check them, the collector back end a config asks for
(``resolve_backend``), the run's config from ``train_ddpg.py``'s command line (``configure``),
and the gain-tuning environment's keyword arguments from the ``env`` group (``env_arguments``).

NumPy-, torch- and MuJoCo-free at import: a bad command line is refused in a moment, and the
scripts that import it can still set their thread variables before NumPy loads.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import operator
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

BACKENDS = ("auto", "local", "multiprocess", "async", "ray")
VALIDATION = "validation"  # eval.trajectory: the validation paths of the training path generator

HIDDEN = 36  # the actor's and critic's layer width (the paper's)
LAYERS = 3  # the actor's hidden layers

DEFAULT_CONFIG = {
    "seed": 0,
    "env": {"robot": "default", "plant": "twin", "randomize": True, "n_moves": 2},
    "ddpg": {"gamma": 0.95, "tau": 0.005, "lr_actor": 1e-4, "lr_critic": 1e-3, "batch_size": 64,
             "buffer_size": 100_000, "updates_per_frame": 1, "update": "direct", "actor_delay_frames": 0,
             "action_l2": 0.0, "twin_q": False, "target_noise": 0.0, "allow_no_updates": False},
    "exploration": {"kind": "gaussian", "sigma_init": 0.3, "sigma_end": 0.05, "annealing_fraction": 0.6},
    "collector": {"total_frames": 30_000, "frames_per_batch": 200, "init_random_frames": 2000, "workers": 1,
                  "backend": "auto", "ray_address": None, "ray_cpus_per_worker": 1},
    "eval": {"every_episodes": 50, "duration_s": None, "trajectory": "eq15", "paths": 6, "margin": False,
             "family": "nominal"},
    "checkpoint": {"every_episodes": 50},
    "threads": 1,
}


class ConfigError(SystemExit):
    """A config value or option that is not allowed, and why (``str(exc)``). A SystemExit, so
    that a script calling ``apply_overrides`` stops with the message; ``train_ddpg.main`` prints
    it as argparse prints its errors and exits with argparse's status, 2."""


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
    from tdcr_twin.tasks.trajectories import load as load_trajectory

    return None if name == VALIDATION else _problem(lambda: load_trajectory(name))


def ranges_problem(ranges: dict) -> str | None:
    """None if ``ranges`` are valid ``RandomizationRanges`` fields with [low, high] pairs."""
    from tdcr_twin.sim.twin import RandomizationRanges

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
             "twin_q": Key(bool), "target_noise": Key(float, ">= 0"), "allow_no_updates": Key(bool)},
    "exploration": {"kind": Key(str, choices=("gaussian", "ou")), "sigma_init": Key(float, ">= 0"),
                    "sigma_end": Key(float, ">= 0"), "annealing_fraction": Key(float, "[0, 1]")},
    "collector": {"total_frames": Key(int, ">= 1"), "frames_per_batch": Key(int, ">= 1"),
                  "init_random_frames": Key(int, ">= 0"), "workers": Key(int, ">= 1"),
                  "backend": Key(str, choices=BACKENDS), "ray_address": Key(str, optional=True),
                  "ray_cpus_per_worker": Key(float, ">= 0")},
    "eval": {"every_episodes": Key(int, ">= 1"), "duration_s": Key(float, "> 0", optional=True),
             "trajectory": Key(str, check=trajectory_problem), "paths": Key(int, ">= 1"), "margin": Key(bool),
             "family": Key(str, choices=("nominal", "robust"))},
    "checkpoint": {"every_episodes": Key(int, ">= 1")},
    "threads": Key(int, ">= 1"),
}
# Cross-key rules (validate_config): ddpg.buffer_size >= ddpg.batch_size; exploration.sigma_end
# <= sigma_init (> 0 for "ou"); collector.total_frames a multiple of frames_per_batch; a run
# that makes DDPG updates (``no_update_problem``) unless ddpg.allow_no_updates; and the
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
    if not d["allow_no_updates"] and (problem := no_update_problem(new)):
        raise ConfigError(f"{problem}: the run would make no DDPG update and export an untrained actor "
                          "(set ddpg.allow_no_updates=true for a run that only collects)")
    if new["eval"]["family"] != "nominal" and (new["eval"]["trajectory"] != VALIDATION or new["env"]["plant"] != "twin"):
        raise ConfigError("eval.family 'robust' needs eval.trajectory='validation' and env.plant='twin' (the robust "
                          "family is of twins)")
    if new["eval"]["margin"] and new["eval"]["trajectory"] != VALIDATION:
        raise ConfigError(f"eval.margin needs eval.trajectory={VALIDATION!r} (the margin cost is the validation "
                          f"paths'), got {new['eval']['trajectory']!r}")
    check_backend(c)
    if any(k not in SCHEMA["env"] for k in new["env"]):
        check_env(new["env"])
    return new


def no_update_problem(cfg: dict) -> str | None:
    """Why a run of ``cfg`` would end without a single DDPG update, or None if it makes some.

    ``train_ddpg.update`` updates after a batch once the run has more than
    ``collector.init_random_frames`` frames and the replay buffer holds ``ddpg.batch_size``
    of them, ``int(ddpg.updates_per_frame x frames)`` times. The last batch ends at
    ``collector.total_frames`` with min(total_frames, buffer_size) frames stored (buffer_size
    >= batch_size is checked first), so the run updates if and only if total_frames >
    init_random_frames, total_frames >= batch_size and updates_per_frame x frames_per_batch
    >= 1."""
    c, d = cfg["collector"], cfg["ddpg"]
    if c["total_frames"] <= c["init_random_frames"]:
        return (f"collector.total_frames ({c['total_frames']}) must be > collector.init_random_frames "
                f"({c['init_random_frames']})")
    if c["total_frames"] < d["batch_size"]:
        return f"collector.total_frames ({c['total_frames']}) must be >= ddpg.batch_size ({d['batch_size']})"
    if int(d["updates_per_frame"] * c["frames_per_batch"]) < 1:
        return (f"ddpg.updates_per_frame x collector.frames_per_batch ({d['updates_per_frame']:g} x "
                f"{c['frames_per_batch']}) must be >= 1")
    return None


def check_env(env_cfg: dict) -> None:
    """Build the gain-tuning environment from ``env_cfg`` once: its constructor checks the
    keyword arguments that SCHEMA does not know. ConfigError ``"env: ..."`` with its message."""
    from tdcr_twin.envs.gain_tuning import MTJGainTuningEnv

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


def resolve_backend(cc: dict) -> tuple[str, int]:
    """(backend, workers) from the collector config, checked."""
    backend, workers = cc.get("backend", "auto"), int(cc.get("workers", 1))
    if backend not in BACKENDS:
        raise ConfigError(f"collector.backend must be one of {list(BACKENDS)}, got {backend!r}")
    if workers < 1:
        raise ConfigError(f"collector.workers must be >= 1, got {workers}")
    if backend == "auto":
        backend = "local" if workers == 1 else "multiprocess"
    if cc.get("ray_address") and backend != "ray":
        raise ConfigError(f"--ray-address is for --collector ray (the collector is {backend})")
    if backend == "async" and workers != 1:
        raise ConfigError(f"--collector async runs one worker process beside the learner, not {workers}")
    if backend == "local" and workers != 1:
        raise ConfigError(f"--collector local runs one environment in this process; for {workers} workers "
                         "use --collector multiprocess or ray")
    if backend != "local" and int(cc["frames_per_batch"]) % workers:
        raise ConfigError(f"collector.frames_per_batch ({cc['frames_per_batch']}) must be a multiple of the "
                         f"number of workers ({workers}): every worker collects an equal share of each batch")
    return backend, workers


RAY_MISSING = ("Ray is not installed; it is an optional extra of tdcr-twin: pip install -e '.[ray]' "
               "(make install includes it)")


def require_ray():
    """The ``ray`` module, or an ImportError that names the optional extra to install."""
    try:
        import ray
    except ImportError as exc:
        raise ImportError(RAY_MISSING) from exc
    return ray


def check_backend(cc: dict) -> tuple[str, int]:
    """``resolve_backend``, and for Ray the import check: a ConfigError that names the extra."""
    backend, workers = resolve_backend(cc)
    if backend == "ray":
        try:
            require_ray()
        except ImportError as exc:
            raise ConfigError(f"--collector ray: {exc}") from exc
    return backend, workers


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


def exploration_config(cfg: dict) -> dict:
    """``cfg["exploration"]`` with ``annealing_frames``: its ``annealing_fraction`` of
    ``collector.total_frames`` (at least 1: a fraction 0 gives sigma_end from the first frame)."""
    ec = cfg["exploration"]
    return {**ec, "annealing_frames": max(1, int(ec["annealing_fraction"] * int(cfg["collector"]["total_frames"])))}


def env_arguments(env_kwargs: dict) -> dict:
    """The gain-tuning environment's keyword arguments from a config's ``env`` group:
    ``ranges`` may be a dict of [low, high] pairs (as in a JSON config) and becomes a
    ``RandomizationRanges``."""
    if isinstance(env_kwargs.get("ranges"), dict):
        from tdcr_twin.sim.twin import RandomizationRanges

        return {**env_kwargs, "ranges": RandomizationRanges.from_dict(env_kwargs["ranges"])}
    return dict(env_kwargs)


def actor_config(env_kwargs: dict) -> dict:
    """What an exported actor of this environment needs (``MTJGainTuningEnv.actor_config``:
    observation scaling, action map, law, envelope), from the config's ``env`` group."""
    from tdcr_twin.envs.gain_tuning import MTJGainTuningEnv

    env = MTJGainTuningEnv(**env_arguments(env_kwargs))
    try:
        return env.actor_config()
    finally:
        env.close()
