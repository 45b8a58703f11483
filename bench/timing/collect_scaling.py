"""Collection scaling of the DDPG training: environment steps per second for 1, 2 and 4 workers,
local, multiprocess (TorchRL MultiSyncCollector) and Ray (TorchRL RayCollector), with the
learner's updates per second alongside.

    OMP_NUM_THREADS=1 .venv/bin/python -m bench.timing.collect_scaling [--frames 1600] [--workers 1 2 4]
        [--plant twin] [--backends local multiprocess ray] [--save]

Every collector is the one ``training/train_ddpg.py --collector ... --workers ...`` builds
(``make_collector``): synchronous, ``frames_per_batch`` 200 split over the workers, the
exploring actor of the paper, the policy weights pushed after every batch. Per row:

1. start-up: building the collector (worker processes or Ray actors, their environments);
2. collection alone: ``--frames`` frames after one warm-up batch, weights pushed after each
   batch as in training, no updates: environment steps per second, and the wall time of one
   step per worker (``workers / rate``: the per-step cost the extrapolation starts from);
3. the training loop: ``--frames`` more frames with one DDPG update per frame (batch 64,
   ``DirectDDPG``) after every batch, as ``train_ddpg.py`` runs: frames per second of the whole
   loop, and the learner's updates per second while it updates.

One torch thread in the learner and in every worker (``WorkerCollector``); the Ray instance is
local, with as many logical CPUs as the largest worker count (more workers than cores share
them). Peak memory: this process (the learner), and the largest worker process reaped.
``--save`` keeps the table (bench/results/collect_scaling.txt, the README's block); a smoke
test: ``--frames 200 --workers 1 --backends local``.
"""

import copy
import logging
import os
import resource
import time

import torch

from bench.common import Bench, parser, peak_mib
from training.factories import (
    make_env,
    make_exploration,
    make_networks,
    make_replay_buffer,
    make_updater,
)
from training.collectors import connect_ray, make_collector
from training.config import DEFAULT_CONFIG

FRAMES_PER_BATCH = 200


def measure(backend: str, workers: int, frames: int, env_cfg: dict) -> dict:
    cfg = copy.deepcopy(DEFAULT_CONFIG)
    cfg["env"] = env_cfg
    cfg["collector"].update(backend=backend, workers=workers, frames_per_batch=FRAMES_PER_BATCH)
    torch.manual_seed(0)
    env = make_env(env_cfg, seed=0)
    actor, critic = make_networks(env)
    explore, noise = make_exploration(actor, env, {"kind": "gaussian", "sigma_init": 0.3, "sigma_end": 0.05,
                                                   "annealing_frames": 2 * frames})
    updater = make_updater(actor, critic, DEFAULT_CONFIG["ddpg"])
    rb = make_replay_buffer(100_000, 64)
    t0 = time.perf_counter()
    collector = make_collector(cfg, explore, total_frames=FRAMES_PER_BATCH + 2 * frames, random_frames=0, seed=0,
                               env=env if backend == "local" else None)
    startup = time.perf_counter() - t0
    it = iter(collector)
    rb.extend(next(it).reshape(-1))  # warm-up batch: environments reset, first policy calls
    seen, t_collect, t_train, t_update, updates = 0, 0.0, 0.0, 0.0, 0
    t0 = time.perf_counter()
    for batch in it:
        n = batch.numel()
        rb.extend(batch.reshape(-1))
        noise.step(n)
        seen += n
        if seen > frames:  # the training loop: one update per frame after every batch
            t1 = time.perf_counter()
            for _ in range(n):
                updater.update(rb.sample())
            t_update += time.perf_counter() - t1
            updates += n
        if backend != "local":
            collector.update_policy_weights_()
        if seen == frames:
            t_collect = time.perf_counter() - t0
            t0 = time.perf_counter()
    t_train = time.perf_counter() - t0
    collector.shutdown()
    steps_per_s = frames / t_collect
    return {"startup_s": startup, "steps_per_s": steps_per_s, "step_ms": 1e3 * workers / steps_per_s,
            "train_fps": (seen - frames) / t_train, "updates_per_s": updates / t_update}


def main(argv=None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--frames", type=int, default=1600, help="frames per phase (a multiple of 200)")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2, 4])
    ap.add_argument("--plant", default="twin", choices=("twin", "pcc", "mixed"))
    ap.add_argument("--backends", nargs="+", default=["local", "multiprocess", "ray"],
                    choices=("local", "multiprocess", "ray"))
    args = ap.parse_args(argv)
    if args.frames % FRAMES_PER_BATCH:
        ap.error(f"--frames must be a multiple of {FRAMES_PER_BATCH}, got {args.frames}")
    logging.getLogger("torchrl").setLevel(logging.WARNING)  # not the replay storage's INFO line on every row
    with Bench("collect_scaling", args, torch_threads=1) as bench:
        env_cfg = {**DEFAULT_CONFIG["env"], "plant": args.plant}
        print(f"Collection scaling, gain-tuning env ({args.plant} plant, randomized), {os.cpu_count()} cores, "
              f"{FRAMES_PER_BATCH} frames per batch, {args.frames} frames per phase, 1 torch thread per process:")
        with bench.table():
            print(f"{'collector':<13} {'workers':>7} {'start-up':>9} {'env steps/s':>12} {'ms/step/worker':>15} "
                  f"{'loop frames/s':>14} {'learner updates/s':>18}")
            started_ray = False
            for backend in args.backends:
                if backend == "ray":
                    started_ray = connect_ray(None, min_cpus=max(args.workers))
                for w in ([1] if backend == "local" else args.workers):
                    r = measure(backend, w, args.frames, env_cfg)
                    print(f"{backend:<13} {w:>7} {r['startup_s']:>8.1f}s {r['steps_per_s']:>12.0f} "
                          f"{r['step_ms']:>15.2f} {r['train_fps']:>14.0f} {r['updates_per_s']:>18.0f}", flush=True)
            if started_ray:
                import ray

                ray.shutdown()
            child = peak_mib(resource.RUSAGE_CHILDREN)
            bench.footer(f" (learner), {child:.0f} MiB (largest worker process reaped); load average at the end "
                         f"{os.getloadavg()[0]:.1f} (other work on the machine shares the cores)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
