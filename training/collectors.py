"""Where the DDPG training's experience is gathered: the collector of each back end
(``make_collector``; the back ends are described in ``training/train_ddpg.py``), its start and
stop around a training loop (``start_collector``, ``stop_collector``), and the Ray connection
(``connect_ray``; ``training.config.require_ray``: the optional extra).

torch, TorchRL and Ray are imported when a collector is made, not with this module.
"""

from __future__ import annotations

import contextlib
import functools
import os
import sys
from pathlib import Path

from training.config import require_ray, resolve_backend
from training.interrupts import ctrl_c_ignored

ROOT = Path(__file__).resolve().parents[1]

def ray_worker_env() -> dict:
    """Ray ``runtime_env`` of the workers: the project root on the import path (for nodes where
    the project is checked out but not installed), one BLAS/OpenMP thread (``training.factories.worker_thread_vars``,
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


def make_collector(cfg: dict, policy, *, total_frames: int, random_frames: int, seed: int, env=None):
    """The collector of ``cfg["collector"]`` (see the module docstring) over ``total_frames``,
    the first ``random_frames`` of them (over all workers) with random actions. ``local`` steps
    ``env`` (made here if None) in this process; the others build their environments in the
    workers from ``cfg["env"]`` and seed them, and their torch generators, from ``seed``.
    A Ray collector needs Ray initialized (``connect_ray``)."""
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


def start_collector(cfg: dict, policy, *, total_frames: int, random_frames: int, seed: int,
                    env=None) -> tuple[object, bool]:
    """``make_collector`` with what its start needs: Ray connected for ``"ray"``
    (``cfg["collector"]["ray_address"]``, or a local instance with a CPU per worker), and
    Ctrl-C ignored while worker processes start (they inherit that, so that it reaches this
    process only). Returns the collector and whether this call started Ray (``stop_collector``
    then shuts it down; so does a failed start)."""
    cc = cfg["collector"]
    backend, workers = resolve_backend(cc)
    started_ray = connect_ray(cc.get("ray_address"), min_cpus=workers) if backend == "ray" else False
    processes = backend in ("multiprocess", "async")
    if processes:
        print(f"starting {workers} worker processes (Ctrl-C is ignored until they run)", file=sys.stderr)
    try:
        with ctrl_c_ignored() if processes else contextlib.nullcontext():
            collector = make_collector(cfg, policy, total_frames=total_frames, random_frames=random_frames,
                                       seed=seed, env=env)
    except BaseException:
        if started_ray:
            require_ray().shutdown()
        raise
    return collector, started_ray


def stop_collector(collector, started_ray: bool, interrupted: bool = False) -> None:
    """Shut ``collector`` (None: nothing to do) down, and Ray if ``start_collector`` started it.
    ``interrupted``: process workers may wait on a batch that is never read; they are terminated
    after 3 s rather than TorchRL's 10."""
    if collector is not None:
        collector.shutdown(timeout=3.0 if interrupted else None)
    if started_ray:
        require_ray().shutdown()
