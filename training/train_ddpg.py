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
(``evaluate_validation``), the selection of ``actor_best.npz`` then never sees the paper's
paths, and ``summary.json`` reports the arm's own at the end as ``report_only_rmse_mm``
(``evaluation.report_paths``: eq. 15 for ``default``, eq. 17 for ``long``); with ``eval.margin``
the baselines' margin cost instead: then ``eval.csv``'s ``rmse_mm`` and ``summary.json``'s
``eval_rmse_mm_*`` are that cost (``summary.json``: ``"eval_cost": "margin"``), ``max_mm`` the
worst nominal run, and the mean RMSE is in TensorBoard's ``eval/nominal_rmse_mm``),
``checkpoint.pt`` (networks, optimizers, replay buffer, RNG states, counters; every
``checkpoint.every_episodes`` and at the end), ``actor_best.npz`` (the best evaluated actor,
for ``tdcr_twin.control.drl.DRLGainTuner``, no torch needed), ``training.png`` and
``summary.json`` (counters; ``wall_s``, the run's wall time [s] including its final
evaluation, which ``final_eval_s`` is; the last and the best evaluation).

The final evaluation (of the last actor, then, for ``eval.trajectory="validation"``, the
report paths of the best) prints a line per run on stderr, with or without ``--no-progress``
(``final evaluation: validation path 3/6, PCC plant: 1.56 mm (1.9 s)``): it can take a minute
or more (validation paths not drawn yet in the process take about 3.5 s each; eq. 17 is 63 s
of simulated time).

Config values (``--set group.key=value``: JSON, or a bare string such as ``env.plant=pcc``;
``--config FILE.json``; a resumed run's ``config.json``; ``--seed``, ``--workers``) are checked
against ``SCHEMA`` (type and range of every key, e.g. ``ddpg.gamma`` in (0, 1),
``collector.total_frames`` an integer >= 1; an integral number such as ``1e5`` counts as an
integer) and the rules between keys (``ddpg.buffer_size >= ddpg.batch_size``,
``collector.total_frames`` a multiple of ``frames_per_batch``, a run that makes DDPG updates:
``collector.total_frames`` > ``init_random_frames`` and >= ``ddpg.batch_size``, unless
``ddpg.allow_no_updates=true`` for a run that only collects, ...) before anything is written.
Further ``env.KEY`` values are keyword arguments of the environment, which checks them.

Ctrl-C stops training: the workers are shut down, the checkpoint is written (a second Ctrl-C
waits for it), and ``--resume`` continues from there (while worker processes start, Ctrl-C is
ignored: they inherit that, so that it reaches this process only). ``--resume`` of a run that already has its
``collector.total_frames`` does nothing (a larger ``--set collector.total_frames`` trains on);
of a run interrupted in its final evaluation, it does that evaluation.

Exit status: 0 done (also: nothing left to do); 2 bad command line or config (one line
``train_ddpg.py: error: ...``, no run folder made); 130 interrupted by Ctrl-C (checkpoint
saved); 1 crashed (a traceback; the checkpoint is saved if the weights are finite), or ended
without a DDPG update where ``ddpg.allow_no_updates`` does not allow that (a line says so).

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
| ddpg.allow_no_updates | false | a run that would end without an update is refused (a smoke test that only collects sets it) |
| ddpg.update | direct | `training.factories.DirectDDPG`: TorchRL's DDPGLoss maths written on the modules (tested equal), 3x faster; `torchrl` runs DDPGLoss itself |
| exploration | Gaussian, sigma 0.3 -> 0.05 over the first 60 % of frames | TorchRL default kind; sigma in action units of [-1, 1] |
| collector.init_random_frames | 2000 | fill the buffer before the first update (about 25 episodes) |
| collector.workers | 1 | environment workers (processes or Ray actors); one worker and the learner fill 2 cores |
| collector.backend | auto | local for one worker, multiprocess (TorchRL MultiSyncCollector) for more; ray on request |
| env | randomize friction/damping (configs/randomization.toml ranges), plant twin | issue 5 |

The script reads as TorchRL's sota-implementations/ddpg recipe (``train``): set up torch, make
the environment, the agent (actor, critic, exploration, the DDPG update with its target networks
and optimizers) and the replay buffer, resume, then the collector and the training loop
(``learn``), the evaluations (``evaluate_actor``) and the summary. Its parts are modules beside it:
``training.config`` (defaults, schema, checks, the command line's config),
``training.factories``, ``training.collectors``, ``training.evaluation`` and
``training.run_folder`` (logs, checkpoint, plot).
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import signal
import sys
import time
from pathlib import Path

# Nothing imported here loads NumPy or torch: a bad command line is refused in a moment, and the
# script sets its thread variables (``one_thread_by_default``) before NumPy loads.
from training.collectors import start_collector, stop_collector
from training.config import (BACKENDS, VALIDATION, ConfigError, actor_config, configure, exploration_config,
                             resolve_backend)
from training.evaluation import evaluate_run, export_actor, report_paths, report_runs
from training.interrupts import ctrl_c_held
from training.run_folder import Checkpoint, EpisodeLog, RunLog, finished, plot_training, trim_log, write_config
from training.threads import one_thread_by_default


def main(argv=None) -> int:
    """The command line: the checked config (exit 2 and one line if it is not allowed), the run
    folder, training. Returns 0 when done, 130 on Ctrl-C (saying what there is to resume)."""
    ap = make_parser()
    args = ap.parse_args(argv)
    out = Path(args.out)
    saved = {}  # "frames": the frame count of the checkpoint on disk (train keeps it up to date)
    try:
        cfg = checked_config(ap, args)
        command = None if args.resume else "python training/train_ddpg.py " + " ".join(
            argv if argv is not None else sys.argv[1:])
        write_config(out, cfg, command)
        return train(cfg, out, resume=args.resume, progress=not args.no_progress, saved=saved)
    except KeyboardInterrupt:
        print(interrupted_note(out, saved, args.resume), file=sys.stderr)
        return 130  # 128 + SIGINT, as a shell reports a process ended by Ctrl-C


def make_parser() -> argparse.ArgumentParser:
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
    return ap


def checked_config(ap: argparse.ArgumentParser, args: argparse.Namespace) -> dict:
    """``configure(args)``; a ConfigError is printed as argparse prints its errors and exits
    with argparse's status, 2."""
    try:
        return configure(args)
    except ConfigError as exc:
        print(f"{ap.prog}: error: {exc}", file=sys.stderr)
        exc.code = 2  # argparse's status for bad input; str(exc) stays the message
        raise


def interrupted_note(out: Path, saved: dict, resume: bool) -> str:
    """What a Ctrl-C left behind, and how to go on."""
    hint = f"continue with --resume (python training/train_ddpg.py --out {out} --resume)"
    if "frames" in saved:
        return f"interrupted at {saved['frames']} frames, checkpoint saved, {hint}"
    if resume:
        return f"interrupted before training resumed: the checkpoint is as it was, {hint}"
    return "interrupted before the first checkpoint: nothing to resume, run the command again"


def train(cfg: dict, out: Path, *, resume: bool, progress: bool, saved: dict) -> int:
    """Train with the checked ``cfg`` into ``out`` (``resume``: from its checkpoint.pt). Keeps
    ``saved["frames"]`` at the frame count of the checkpoint on disk. Returns 0 when done."""
    from training.factories import (Agent, make_env, make_exploration, make_networks, make_replay_buffer,
                                    make_updater, set_up_torch)  # torch: only now

    seed = int(cfg["seed"])
    set_up_torch(cfg["threads"], seed)
    env = make_env(cfg["env"], seed=seed)
    actor, critic = make_networks(env)
    explore, noise = make_exploration(actor, env, exploration_config(cfg))
    updater = make_updater(actor, critic, cfg["ddpg"])  # the DDPG loss, its target networks and optimizers
    rb = make_replay_buffer(int(cfg["ddpg"]["buffer_size"]), int(cfg["ddpg"]["batch_size"]))
    agent = Agent(actor, critic, explore, noise, updater)
    checkpoint = Checkpoint(out / "checkpoint.pt", agent, rb, saved)
    state = resume_run(checkpoint, env, out, seed) if resume else new_state()
    if nothing_left(cfg, out, state):
        return 0  # the run is complete, as asked
    with RunLog(out) as log:
        evaluate = functools.partial(evaluate_actor, cfg, out, agent.actor, actor_config(cfg["env"]), state, log)
        finite = learn(cfg, agent, rb, env, state, log, evaluate, checkpoint, progress=progress)
        final, report, final_eval_s = final_evaluation(cfg, out, evaluate)
    state["wall_s"] += final_eval_s  # the run's wall time includes its final evaluation
    if finite:
        checkpoint.save(state)  # with the final evaluation's best actor
    plot_training(out)
    write_summary(out, cfg, state, final, report, final_eval_s)
    if state["updates"] == 0:
        allowed = cfg["ddpg"]["allow_no_updates"]
        print(f"train_ddpg.py: {'note' if allowed else 'error'}: the run made no DDPG update "
              f"({state['frames']} frames, collector.init_random_frames={cfg['collector']['init_random_frames']}): "
              f"actor_best.npz is the untrained actor{'' if allowed else ' (ddpg.allow_no_updates is false)'}",
              file=sys.stderr)
        return 0 if allowed else 1
    return 0


def final_note(line: str) -> None:
    """One line of the final evaluation on stderr, at once."""
    print(f"final evaluation: {line}", file=sys.stderr, flush=True)


def final_evaluation(cfg: dict, out: Path, evaluate) -> tuple[float, dict | None, float]:
    """The last actor evaluated (``evaluate``, as during training) and, for an actor chosen on
    the validation paths, the best one's RMSE on the arm's paper paths (``report_runs``: reports
    only), each run noted on stderr (``final_note``). Returns (the last actor's score [mm], the
    report ``{path: RMSE [mm]}`` or None, the wall time of it all [s])."""
    t0 = time.perf_counter()
    e = cfg["eval"]
    validation = e["trajectory"] == VALIDATION
    what = f"{e['paths']} validation path{'s' * (e['paths'] != 1)}" if validation else str(e["trajectory"])
    if validation:
        paths = report_paths(cfg["env"]["robot"])
        what += f", then the best actor on {', '.join(paths) or 'no paper path (none in its workspace)'}"
    final_note(f"the last actor on {what}")
    final = evaluate(note=final_note)
    report = None
    if validation and (out / "actor_best.npz").exists():
        report = report_runs(out / "actor_best.npz", cfg["env"]["robot"], paths, note=final_note)
    seconds = time.perf_counter() - t0
    final_note(f"done in {seconds:.1f} s")
    return final, report, seconds


def new_state() -> dict:
    """The counters of a new run (checkpointed as ``state``)."""
    return {"frames": 0, "episodes": 0, "updates": 0, "best_rmse_mm": float("inf"), "wall_s": 0.0}


def episode_seed(seed: int, state: dict) -> int:
    """The seed of the environments from ``state``'s episode count on: a resumed run draws fresh
    episodes, not the first ones again."""
    return seed + 1000 * (state["episodes"] + 1)


def resume_run(checkpoint: Checkpoint, env, out: Path, seed: int) -> dict:
    """The run's counters from its checkpoint (networks, optimizers, noise, replay buffer and
    torch's generator restored), the environment reseeded, the log rows written after the
    checkpoint (a killed run) dropped."""
    state = checkpoint.load()
    env.set_seed(episode_seed(seed, state))
    for name in ("log.csv", "eval.csv"):
        trim_log(out / name, state["episodes"])
    print(f"resumed at {state['frames']} frames, {state['episodes']} episodes, {state['updates']} updates",
          file=sys.stderr)
    return state


def nothing_left(cfg: dict, out: Path, state: dict) -> bool:
    """Whether the run has its ``collector.total_frames`` and its final evaluation (then it says
    so). A run interrupted in its final evaluation has that left to do."""
    total = int(cfg["collector"]["total_frames"])
    if total - state["frames"] <= 0 and finished(out, state["frames"]):
        print(f"nothing left to do: the run has its collector.total_frames ({total}); set a larger one with --set "
              "collector.total_frames=N to train on", file=sys.stderr)
        return True
    return False


def learn(cfg: dict, agent, rb, env, state: dict, log: RunLog, evaluate, checkpoint: Checkpoint, *,
          progress: bool) -> bool:
    """The training loop up to ``collector.total_frames``: each collected batch is stored, its
    ended episodes logged, learned from (``update``), the weights pushed to the workers, and
    the actor evaluated (``evaluate()``) and the checkpoint saved every so many episodes. The
    learner and the replay buffer stay here; worker environments (if any) are seeded from the
    episode count (``episode_seed``). No collector if only the final evaluation is missing.
    On the way out (also on Ctrl-C or an error) the collector stops and the checkpoint is
    saved if the weights are finite; returns whether they are."""
    from tqdm import tqdm

    cc, every_eval, every_ckpt = cfg["collector"], cfg["eval"]["every_episodes"], cfg["checkpoint"]["every_episodes"]
    backend, _ = resolve_backend(cc)
    next_eval, next_ckpt = next_multiple(state["episodes"], every_eval), next_multiple(state["episodes"], every_ckpt)
    episodes = EpisodeLog(agent.critic, float(cfg["ddpg"]["gamma"]), log, state)
    bar = tqdm(total=int(cc["total_frames"]), initial=state["frames"], unit="frame", disable=not progress,
               file=sys.stderr)
    t0 = time.perf_counter() - state["wall_s"]
    last_eval = float("nan")
    collector, started_ray, interrupted = None, False, False
    try:
        if int(cc["total_frames"]) > state["frames"]:
            collector, started_ray = start_collector(
                cfg, agent.explore, total_frames=int(cc["total_frames"]) - state["frames"],
                random_frames=max(0, int(cc["init_random_frames"]) - state["frames"]),
                seed=episode_seed(int(cfg["seed"]), state), env=env)
            t0 = time.perf_counter() - state["wall_s"]  # training time: from here
        for batch in collector if collector is not None else ():
            n = batch.numel()
            rb.extend(batch.reshape(-1))
            state["frames"] += n
            bar.update(n)
            agent.noise.step(n)
            episodes.add(batch, wall_s=round(time.perf_counter() - t0, 2))
            update(agent, rb, state, cfg, n)
            if backend != "local":
                # Every batch, updates or not: the annealed noise changes too. (Process workers on
                # this machine read the weights from shared memory and see changes at once; Ray
                # actors only what is pushed: pushing every round keeps the two the same.)
                collector.update_policy_weights_()
            if state["episodes"] >= next_eval:
                last_eval = evaluate()
                next_eval += every_eval
            if state["episodes"] >= next_ckpt:
                state["wall_s"] = time.perf_counter() - t0
                checkpoint.save(state)
                next_ckpt += every_ckpt
            bar.set_postfix(episodes=state["episodes"], updates=state["updates"], eval_mm=f"{last_eval:.1f}")
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:  # also on Ctrl-C (a second one waits for this) or an error
        with ctrl_c_held("Ctrl-C: stopping the workers and writing the checkpoint first"):
            bar.close()
            stop_collector(collector, started_ray, interrupted)
            state["wall_s"] = time.perf_counter() - t0
            finite = agent.finite()
            if finite:
                checkpoint.save(state)  # never over a good one with broken weights
            else:
                print("non-finite network weights: the last checkpoint is kept", file=sys.stderr)
    return finite


def next_multiple(episodes: int, every: int) -> int:
    """The first multiple of ``every`` after ``episodes``: when the next evaluation or checkpoint is due."""
    return (episodes // every + 1) * every


def update(agent, rb, state: dict, cfg: dict, frames: int) -> None:
    """``ddpg.updates_per_frame`` DDPG updates for each of the ``frames`` new frames, once
    ``collector.init_random_frames`` are collected and the buffer holds a batch; the critic's
    only until ``ddpg.actor_delay_frames``."""
    dc = cfg["ddpg"]
    if state["frames"] > int(cfg["collector"]["init_random_frames"]) and len(rb) >= dc["batch_size"]:
        actor_too = state["frames"] > int(dc["actor_delay_frames"])  # the critic learns first
        for _ in range(int(dc["updates_per_frame"] * frames)):
            agent.updater.update(rb.sample(), actor=actor_too)
            state["updates"] += 1


def evaluate_actor(cfg: dict, out: Path, actor, env_config: dict, state: dict, log: RunLog,
                   note=None) -> float:
    """Export the actor (``actor_last.npz``, with the environment's ``env_config``), evaluate
    it as ``cfg["eval"]`` says (``evaluate_run``; ``note``: given a line per run), log the
    result (``eval.csv``, TensorBoard) and keep the best actor so far as ``actor_best.npz``.
    Returns its score [mm]."""
    path = export_actor(actor, env_config, out / "actor_last.npz",
                        {"seed": int(cfg["seed"]), "episodes": state["episodes"], "frames": state["frames"]})
    result = evaluate_run(path, cfg, note=note)
    if "nominal_mm" in result:  # the validation paths' mean RMSE, whatever the cost
        log.scalar("eval/nominal_rmse_mm", result["nominal_mm"], state["frames"])
    r = result["rmse_mm"]
    log.evaluation([state["episodes"], state["frames"], r["norm"], r["x"], r["y"], r["z"], result["max_mm"]],
                   state["frames"])
    if r["norm"] < state["best_rmse_mm"]:
        state["best_rmse_mm"] = r["norm"]
        os.replace(path, out / "actor_best.npz")
    return r["norm"]


def write_summary(out: Path, cfg: dict, state: dict, final: float, report: dict | None, final_eval_s: float) -> None:
    """``summary.json`` (also printed): counters, wall time [s] (``wall_s``, the whole run's;
    ``final_eval_s``, its final evaluation's), the last and the best evaluation [mm] and, for
    an actor chosen on the validation paths, its RMSE on the arm's paper paths (``report``:
    reports only)."""
    summary = {"episodes": state["episodes"], "frames": state["frames"], "updates": state["updates"],
               "wall_s": round(state["wall_s"], 1), "final_eval_s": round(final_eval_s, 1),
               "eval_trajectory": cfg["eval"].get("trajectory", "eq15"),
               "eval_cost": "margin" if cfg["eval"].get("margin") else "rmse",
               "eval_rmse_mm_last": final, "eval_rmse_mm_best": state["best_rmse_mm"]}
    if report is not None:  # the arm's paper paths with the actor chosen on the validation paths
        summary["report_only_rmse_mm"] = report
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary))


if __name__ == "__main__":
    one_thread_by_default()  # before NumPy loads (nothing above loads it)
    status = main()
    # Done: a late Ctrl-C must not break the interpreter's clean-up (Ray's and OpenGL's exit
    # handlers take a moment) with a traceback.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    raise SystemExit(status)
