"""Learner throughput of the DDPG training, and the whole loop against Stable-Baselines3.

    OMP_NUM_THREADS=1 .venv/bin/python -m bench.timing.train_throughput [--updates 2000] [--frames 3000] [--save]

1. DDPG updates per second at batch 64 with the paper's networks (replay sampling, the
   losses, one backward pass of loss_actor + loss_value, two Adam steps, the soft target
   update), one torch thread, for 12 observations (the gain-tuning environment) and for
   Pendulum-v1 (3), through TorchRL's DDPGLoss and through ``DirectDDPG`` (the same maths,
   tested equal), the two in turn on one replay buffer (the median of five rounds; measured so
   since December 22, the saved table before). Target:
   >= 500 per second.
2. The whole loop on Pendulum-v1 (environment steps plus one update per step, after 1000
   random frames) in frames per second: ours (training.factories, the loop of
   train_ddpg.py) and Stable-Baselines3's DDPG with the same networks and batch size, if
   it is installed (``pip install -e '.[bench]'``).
3. The same loop on the gain-tuning environment of ``configs/ddpg_compliance.json`` (twin
   plant, four training paths), side by side: ours with the environment in this process
   (``collector.backend="local"``), ours with it in a worker process that keeps collecting
   while this one updates (``"async"``: the two cores overlap), and Stable-Baselines3's DDPG.
   Target (issue 16): async at least 1.5 times SB3.

Thread counts: torch uses one thread (set here), the BLAS libraries too with OMP_NUM_THREADS=1.
``--save`` keeps the printout (bench/results/train_throughput.txt, the README's block); a smoke
test: ``--updates 150 --frames 200 --random-frames 100 --paths 1``.
"""

import json
import statistics
import time
from pathlib import Path

from torchrl.collectors import Collector
from torchrl.envs import Compose, GymEnv, InitTracker, RewardSum, StepCounter, TransformedEnv

from bench.common import Bench, parser
from training.factories import make_exploration, make_networks, make_replay_buffer, make_updater

ROOT = Path(__file__).resolve().parents[2]


def build(env, kind: str):
    actor, critic = make_networks(env)
    updater = make_updater(actor, critic, {"gamma": 0.99, "tau": 0.005, "lr_actor": 1e-4, "lr_critic": 1e-3,
                                           "update": kind})
    return actor, updater


def updates_per_second(env, n: int, kinds=("torchrl", "direct"), fill: int = 1000, rounds: int = 5) -> dict:
    """Updates per second of each of ``kinds`` on one replay buffer of ``fill`` frames of
    ``env``: after 50 warm-up updates each, ``rounds`` rounds of ``n / rounds`` updates of each
    kind in turn (A B, then B A, ...); the median round. Taking turns keeps the comparison fair when
    other work on the machine comes and goes."""
    rb = make_replay_buffer(10_000, 64)
    rb.extend(env.rollout(fill, break_when_any_done=False))
    updaters = {kind: build(env, kind)[1] for kind in kinds}
    for updater in updaters.values():
        for _ in range(50):
            updater.update(rb.sample())
    per_round = max(1, n // rounds)
    rates = {kind: [] for kind in kinds}
    for r in range(rounds):  # A B, B A, A B, ...: neither kind always goes first
        for kind, updater in (list(updaters.items()) if r % 2 == 0 else list(updaters.items())[::-1]):
            t0 = time.perf_counter()
            for _ in range(per_round):
                updater.update(rb.sample())
            rates[kind].append(per_round / (time.perf_counter() - t0))
    return {kind: statistics.median(r) for kind, r in rates.items()}


def _timed_loop(env, make_collector, frames: int, kind: str, random_frames: int, updates: bool,
                push_weights: bool) -> float:
    """Frames per second of collection plus one update per frame after ``random_frames``;
    ``make_collector(policy, total_frames)`` builds the collector."""
    actor, updater = build(env, kind)
    explore, noise = make_exploration(actor, env, {"kind": "gaussian", "sigma_init": 0.3, "sigma_end": 0.05,
                                                   "annealing_frames": frames})
    rb = make_replay_buffer(100_000, 64)
    collector = make_collector(explore, frames + random_frames)
    seen, t0 = 0, None
    for batch in collector:
        rb.extend(batch.reshape(-1))
        seen += batch.numel()
        noise.step(batch.numel())
        if seen > random_frames:
            if t0 is None:
                t0, start = time.perf_counter(), seen
            for _ in range(batch.numel() if updates else 0):
                updater.update(rb.sample())
            if push_weights:
                collector.update_policy_weights_()
    collector.shutdown()
    return (seen - start) / (time.perf_counter() - t0)


def loop_frames_per_second(env, frames: int, kind: str = "direct", random_frames: int = 1000,
                           updates: bool = True) -> float:
    def make(policy, total):
        return Collector(env, policy, frames_per_batch=100, total_frames=total, init_random_frames=random_frames)

    return _timed_loop(env, make, frames, kind, random_frames, updates, push_weights=False)


def async_frames_per_second(env_kwargs: dict, frames: int, random_frames: int = 1000) -> float:
    """The loop of ``loop_frames_per_second`` with the environment in a worker process that
    keeps collecting while this process updates (train_ddpg.py's ``collector.backend="async"``)."""
    import functools

    from training.factories import LearnerMultiAsyncCollector, WorkerCollector, make_env

    def make(policy, total):
        return LearnerMultiAsyncCollector([functools.partial(make_env, env_kwargs)], policy, frames_per_batch=100,
                                          total_frames=total, init_random_frames=random_frames,
                                          collector_class=WorkerCollector)

    return _timed_loop(make_env(env_kwargs, seed=0), make, frames, "direct", random_frames, True, push_weights=True)


def sb3_frames_per_second(frames: int, random_frames: int = 1000, env=None) -> float | None:
    """SB3's DDPG with the paper's actor and a critic of the same width, batch 64, one update
    per step, on ``env`` (a Gymnasium env; Pendulum-v1 if None)."""
    try:
        import gymnasium as gym
        import numpy as np
        from stable_baselines3 import DDPG
        from stable_baselines3.common.noise import NormalActionNoise
    except ImportError:
        return None
    env = gym.make("Pendulum-v1") if env is None else env
    n_act = env.action_space.shape[0]
    model = DDPG("MlpPolicy", env, batch_size=64, learning_starts=random_frames, train_freq=1, gradient_steps=1,
                 action_noise=NormalActionNoise(np.zeros(n_act), 0.3 * np.ones(n_act)),
                 policy_kwargs={"net_arch": {"pi": [36, 36, 36], "qf": [36, 36, 36, 36]}}, device="cpu", seed=0)
    model.learn(random_frames)
    t0 = time.perf_counter()
    model.learn(frames, reset_num_timesteps=False)
    return frames / (time.perf_counter() - t0)


def main(argv=None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--updates", type=int, default=2000)
    ap.add_argument("--frames", type=int, default=3000)
    ap.add_argument("--random-frames", type=int, default=1000,
                    help="random frames before the timed loops, and the replay buffer's fill for the updates")
    ap.add_argument("--paths", type=int, default=4, help="training paths of the gain-tuning environment in part 3")
    args = ap.parse_args(argv)
    n, frames, rf = args.updates, args.frames, args.random_frames

    def pendulum():
        return TransformedEnv(GymEnv("Pendulum-v1"), Compose(StepCounter(), InitTracker(), RewardSum()))

    from tdcr_twin.envs.gain_tuning import MTJGainTuningEnv
    from training.factories import make_env

    with Bench("train_throughput", args, torch_threads=1):
        tuning = make_env({"plant": "twin"}, seed=0)
        print("DDPG updates per second, batch 64, paper networks, 1 torch thread (target >= 500):")
        rates = {"tuning": updates_per_second(tuning, n, fill=rf), "pendulum": updates_per_second(pendulum(), n, fill=rf)}
        for kind in ("torchrl", "direct"):
            print(f"  {kind:<8} gain-tuning observations (12): {rates['tuning'][kind]:6.0f} /s   "
                  f"Pendulum-v1 (3): {rates['pendulum'][kind]:6.0f} /s")
        print("Whole loop, one update per environment step, frames per second:")
        print("  collection alone (no updates), Pendulum-v1:  "
              f"{loop_frames_per_second(pendulum(), frames, random_frames=rf, updates=False):7.0f}")
        print("  ours (torchrl update), Pendulum-v1:          "
              f"{loop_frames_per_second(pendulum(), frames, 'torchrl', random_frames=rf):7.0f}")
        print("  ours (direct update), Pendulum-v1:           "
              f"{loop_frames_per_second(pendulum(), frames, 'direct', random_frames=rf):7.0f}")
        sb3 = sb3_frames_per_second(frames, rf)
        print("  Stable-Baselines3 DDPG, Pendulum-v1:         "
              + (f"{sb3:7.0f}" if sb3 else "not installed (pip install -e '.[bench]')"))
        cfg = json.loads((ROOT / "configs" / "ddpg_compliance.json").read_text())
        kwargs = {**cfg["env"], "plant": "twin", "n_paths": args.paths}
        print(f"The gain-tuning environment of configs/ddpg_compliance.json (twin plant, {kwargs['n_paths']} paths), "
              "one update per step, frames per second (side by side):")
        local = loop_frames_per_second(make_env(kwargs, seed=0), frames, "direct", random_frames=rf)
        overlapped = async_frames_per_second(kwargs, frames, rf)
        sb3 = sb3_frames_per_second(frames, rf, env=MTJGainTuningEnv(**kwargs))
        print(f"  ours, environment in this process (local):     {local:7.0f}")
        print(f"  ours, environment in a worker process (async): {overlapped:7.0f}")
        if sb3:
            print(f"  Stable-Baselines3 DDPG:                        {sb3:7.0f}")
            print(f"  async / SB3: {overlapped / sb3:.2f}x   local / SB3: {local / sb3:.2f}x   (target: async >= 1.5x)")
        else:
            print("  Stable-Baselines3 DDPG: not installed (pip install -e '.[bench]')")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
