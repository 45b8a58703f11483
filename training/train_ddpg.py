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
worker, multiprocess for more. Every backend is synchronous: each batch holds
``frames_per_batch / workers`` frames of every worker, the replay buffer and the updates stay
in this process, and the policy weights (with the exploration noise's annealed sigma) are
pushed to the workers after every batch. Worker ``i`` gets the environment and
torch seeds of TorchRL's ``set_seed`` chain from the run's seed, so a multiprocess and a Ray
run with the same seed and worker count log the same episodes and learn the same weights.

Writes into ``--out``: ``config.json``, ``log.csv`` and TensorBoard events (per episode:
return, steps, average discounted return and the critic's estimate at the start state),
``eval.csv`` (deterministic eq. 15, or ``eval.trajectory``, on the nominal twin every
``eval.every_episodes``),
``checkpoint.pt`` (networks, optimizers, replay buffer, RNG states, counters; every
``checkpoint.every_episodes`` and at the end), ``actor_best.npz`` (the best evaluated actor,
for ``tdcr_twin.control.drl.DRLGainTuner``, no torch needed) and ``training.png``.

Hyperparameters (the paper's table is not available; each value's source):

| key | value | source |
|---|---|---|
| ddpg.gamma | 0.95 | short episodes (about 80 steps); horizon 1/(1-gamma) = 20 steps = 1 s, the settling time of the loop |
| ddpg.tau | 0.005 | TorchRL and Stable-Baselines3 DDPG defaults (Lillicrap et al. used 0.001 with far longer runs) |
| ddpg.lr_actor / lr_critic | 1e-4 / 1e-3 | Lillicrap et al. 2015 |
| ddpg.batch_size | 64 | Lillicrap et al. 2015 |
| ddpg.buffer_size | 100000 | all of a 30-minute run fits |
| ddpg.updates_per_frame | 1 | one update per environment step, as in the issue's throughput target |
| ddpg.update | direct | `training.factories.DirectDDPG`: TorchRL's DDPGLoss maths written on the modules (tested equal), 3x faster; `torchrl` runs DDPGLoss itself |
| exploration | Gaussian, sigma 0.3 -> 0.05 over the first 60 % of frames | TorchRL default kind; sigma in action units of [-1, 1] |
| collector.init_random_frames | 2000 | fill the buffer before the first update (about 25 episodes) |
| collector.workers | 1 | environment workers (processes or Ray actors); one worker and the learner fill 2 cores |
| collector.backend | auto | local for one worker, multiprocess (TorchRL MultiSyncCollector) for more; ray on request |
| env | randomize friction/damping (configs/randomization.toml ranges), plant twin | issue 5 |
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import logging
import os
import random
import sys
import time
from pathlib import Path

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

DEFAULT_CONFIG = {
    "seed": 0,
    "env": {"robot": "default", "plant": "twin", "randomize": True, "n_moves": 2},
    "ddpg": {"gamma": 0.95, "tau": 0.005, "lr_actor": 1e-4, "lr_critic": 1e-3, "batch_size": 64,
             "buffer_size": 100_000, "updates_per_frame": 1, "update": "direct"},
    "exploration": {"kind": "gaussian", "sigma_init": 0.3, "sigma_end": 0.05, "annealing_fraction": 0.6},
    "collector": {"total_frames": 30_000, "frames_per_batch": 200, "init_random_frames": 2000, "workers": 1,
                  "backend": "auto", "ray_address": None, "ray_cpus_per_worker": 1},
    "eval": {"every_episodes": 50, "duration_s": None, "trajectory": "eq15"},
    "checkpoint": {"every_episodes": 50},
    "threads": 1,
}


def parse_value(text: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def apply_overrides(cfg: dict, overrides: list[str]) -> dict:
    cfg = copy.deepcopy(cfg)
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"--set needs group.key=value, got {item!r}")
        *groups, last = key.split(".")
        node = cfg
        for g in groups:
            if g not in node or not isinstance(node[g], dict):
                raise SystemExit(f"--set {key}: no config group {g!r} (groups: {sorted(k for k in cfg if isinstance(cfg[k], dict))})")
            node = node[g]
        if last not in node and groups != ["env"]:
            raise SystemExit(f"--set {key}: unknown key {last!r} (keys: {sorted(node)})")
        node[last] = parse_value(value)
    return cfg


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


def export_actor(actor, env_config: dict, path: Path, provenance: dict) -> Path:
    """The actor's linear layers and the environment's mappings, for DRLGainTuner."""
    import torch

    from tdcr_twin.control.drl import save_actor

    layers = [m for m in actor.modules() if isinstance(m, torch.nn.Linear)]
    weights = [(m.weight.detach().cpu().numpy(), m.bias.detach().cpu().numpy()) for m in layers]
    return save_actor(path, weights, {**env_config, **provenance})


def evaluate_path(actor_file: Path, robot_name: str, duration_s=None, trajectory: str = "eq15") -> dict:
    """Deterministic tracking of ``trajectory`` (eq15 or eq17) on the nominal twin with the
    exported actor (the NumPy path that the demo and the hardware run)."""
    from tdcr_twin.control import MTJController
    from tdcr_twin.control.baselines import baseline_params
    from tdcr_twin.control.drl import DRLGainTuner
    from tdcr_twin.evaluation import track
    from tdcr_twin.plants import TwinPlant
    from tdcr_twin.robot import load
    from tdcr_twin.trajectories import eq15, eq17

    robot = load(robot_name)
    traj = {"eq15": eq15, "eq17": eq17}[trajectory]()
    res = track(MTJController(robot, baseline_params()), DRLGainTuner.load(actor_file), TwinPlant(robot), traj,
                duration_s=duration_s)
    return res.metrics


BACKENDS = ("auto", "local", "multiprocess", "ray")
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
    not an installed package), one BLAS/OpenMP thread, and the driver's MuJoCo GL back end.
    Local workers inherit the driver's environment, workers on other nodes of a cluster do not."""
    pythonpath = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
    env = {"PYTHONPATH": pythonpath, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
           "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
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

    from torchrl.collectors import Collector, MultiSyncCollector
    from torchrl.envs.utils import ExplorationType

    from training.factories import WorkerCollector, make_env

    cc = cfg["collector"]
    backend, workers = resolve_backend(cc)
    common = {"frames_per_batch": int(cc["frames_per_batch"]), "total_frames": total_frames,
              "exploration_type": ExplorationType.RANDOM}
    if backend == "local":
        env = make_env(cfg["env"], seed=seed) if env is None else env
        return Collector(env, policy, init_random_frames=random_frames, **common)
    env_fns = [functools.partial(make_env, cfg["env"]) for _ in range(workers)]
    if backend == "multiprocess":
        # Each process worker counts init_random_frames over its own frames: give it its share.
        collector = MultiSyncCollector(env_fns, policy, init_random_frames=random_frames // workers,
                                       collector_class=WorkerCollector, **common)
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
    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
    fig, ax = plt.subplots(1, 3, figsize=(15, 4), constrained_layout=True)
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
    evals = out / "eval.csv"
    if evals.exists():
        er = list(csv.DictReader(open(evals)))
        if er:
            twin = ax[0].twinx()
            twin.plot([int(r["episode"]) for r in er], [float(r["rmse_mm"]) for r in er], "k.-", label="eq. 15 RMSE")
            twin.set_ylabel("eq. 15 RMSE on the twin [mm]")
    fig.suptitle("DDPG gain tuning on the twin (paper Figure 7)")
    fig.savefig(out / "training.png", dpi=100)
    plt.close(fig)
    return out / "training.png"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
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
    cli = {k: v for k, v in (("backend", args.collector), ("workers", args.workers),
                             ("ray_address", args.ray_address)) if v is not None}

    out = Path(args.out)
    ckpt_path = out / "checkpoint.pt"
    if args.resume:
        if not ckpt_path.exists():
            raise SystemExit(f"--resume: no checkpoint at {ckpt_path}")
        cfg = apply_overrides(json.loads((out / "config.json").read_text()), args.set)  # e.g. more frames
        cfg["collector"] = {**DEFAULT_CONFIG["collector"], **cfg["collector"], **cli}  # e.g. resume on Ray
        backend, workers = check_backend(cfg["collector"])
        (out / "config.json").write_text(json.dumps(cfg, indent=2))
    else:
        cfg = copy.deepcopy(DEFAULT_CONFIG)
        if args.config:
            for k, v in json.loads(Path(args.config).read_text()).items():
                cfg[k] = {**cfg[k], **v} if isinstance(v, dict) else v
        cfg = apply_overrides(cfg, args.set)
        if args.seed is not None:
            cfg["seed"] = args.seed
        cfg["collector"].update(cli)
        backend, workers = check_backend(cfg["collector"])  # before anything is written
        out.mkdir(parents=True, exist_ok=True)
        (out / "config.json").write_text(json.dumps(cfg, indent=2))
        (out / "command.txt").write_text("python training/train_ddpg.py " + " ".join(
            argv if argv is not None else sys.argv[1:]) + "\n")

    import numpy as np
    import torch
    from tqdm import tqdm

    torch.set_num_threads(int(cfg["threads"]))  # the learner's; every worker sets its own (WorkerCollector)
    logging.getLogger("torchrl").setLevel(logging.WARNING)  # its INFO lines (storage set-up) are not ours
    from torchrl.record.loggers import TensorboardLogger

    from training.factories import make_env, make_exploration, make_networks, make_replay_buffer, make_updater

    seed = int(cfg["seed"])
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    env = make_env(cfg["env"], seed=seed)
    actor, critic = make_networks(env)
    cc, dc, ec = cfg["collector"], cfg["ddpg"], cfg["exploration"]
    total = int(cc["total_frames"])
    explore, noise = make_exploration(actor, env, {**ec, "annealing_frames": int(ec["annealing_fraction"] * total)})
    updater = make_updater(actor, critic, dc)
    rb = make_replay_buffer(int(dc["buffer_size"]), int(dc["batch_size"]))
    state = {"frames": 0, "episodes": 0, "updates": 0, "best_rmse_mm": float("inf"), "wall_s": 0.0}

    if args.resume:
        ck = torch.load(ckpt_path, weights_only=False)
        updater.load_state_dict(ck["updater"])
        noise.load_state_dict(ck["noise"])
        rb.load_state_dict(ck["replay_buffer"])
        set_rng_states(ck["rng"])
        state = ck["state"]
        env.set_seed(seed + 1000 * (state["episodes"] + 1))  # fresh episodes, not the first ones again
        for name in ("log.csv", "eval.csv"):  # rows written after the checkpoint (a killed run) go
            trim_log(out / name, state["episodes"])
        print(f"resumed at {state['frames']} frames, {state['episodes']} episodes, {state['updates']} updates",
              file=sys.stderr)

    remaining = total - state["frames"]
    if remaining <= 0:
        print("nothing left to do: total_frames reached", file=sys.stderr)
        return 0
    random_frames = max(0, int(cc["init_random_frames"]) - state["frames"])
    # The learner and the replay buffer stay here; worker environments (if any) are seeded from
    # the episode count, so that a resumed run draws fresh episodes.
    started_ray = connect_ray(cc.get("ray_address"), min_cpus=workers) if backend == "ray" else False
    collector = make_collector(cfg, explore, total_frames=remaining, random_frames=random_frames,
                               seed=seed + 1000 * (state["episodes"] + 1), env=env)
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
    env_config = env.base_env._env.unwrapped.actor_config()  # for the exported actor
    gamma = float(dc["gamma"])

    def save_checkpoint():
        torch.save({"updater": updater.state_dict(), "noise": noise.state_dict(),
                    "replay_buffer": rb.state_dict(), "rng": rng_states(), "state": state}, out / "checkpoint.tmp")
        os.replace(out / "checkpoint.tmp", ckpt_path)  # never a half-written checkpoint

    def evaluate():
        path = export_actor(actor, env_config, out / "actor_last.npz",
                            {"seed": seed, "episodes": state["episodes"], "frames": state["frames"]})
        m = evaluate_path(path, cfg["env"]["robot"], cfg["eval"]["duration_s"], cfg["eval"].get("trajectory", "eq15"))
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
    bar = tqdm(total=total, initial=state["frames"], unit="frame", disable=args.no_progress, file=sys.stderr)
    t0 = time.perf_counter() - state["wall_s"]
    last_eval = float("nan")
    pending = {}  # per worker row: the rewards of the episode under way and its first transition
    try:
        for batch in collector:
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
                for _ in range(int(dc["updates_per_frame"] * n)):
                    updater.update(rb.sample())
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
    finally:
        bar.close()
        collector.shutdown()
        if started_ray:
            require_ray().shutdown()
        state["wall_s"] = time.perf_counter() - t0
        if all(bool(torch.isfinite(q).all()) for q in list(actor.parameters()) + list(critic.parameters())):
            save_checkpoint()  # on Ctrl-C or an error too, but never over a good one with broken weights
        else:
            print("non-finite network weights: the last checkpoint is kept", file=sys.stderr)
        log_f.close()
    final = evaluate()
    eval_f.close()
    save_checkpoint()  # with the final evaluation's best actor
    plot_training(out)
    summary = {"episodes": state["episodes"], "frames": state["frames"], "updates": state["updates"],
               "wall_s": round(state["wall_s"], 1), "eval_trajectory": cfg["eval"].get("trajectory", "eq15"),
               "eval_rmse_mm_last": final, "eval_rmse_mm_best": state["best_rmse_mm"]}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
