"""Sweeps of the DRL-MTJ training on Ray Tune: seeds x hyperparameters x randomization ranges,
every trial a ``train_ddpg.py`` run judged by the transfer table's metric.

    .venv/bin/python training/sweep.py --out runs/sweep --seeds 0 1 2 \\
        --grid 'ddpg.lr_actor=[1e-4, 3e-4]' --grid 'exploration.sigma_init=[0.2, 0.3]' \\
        --ranges 'training={}' --ranges 'wide={"damping_scale": [0.25, 4.0], "tendon_friction_n": [0.0, 4.0]}' \\
        --set collector.total_frames=30000 [--twins 20] [--ray-address ADDR] [--cpus-per-trial 1]
    .venv/bin/python training/sweep.py --out runs/sweep --resume     # after a crash, Ctrl-C or a lost node

Trials: the grid product of ``--seeds``, every ``--grid KEY=JSON-list`` (a ``train_ddpg.py``
config key, as ``--set`` takes it) and the named ``--ranges NAME=JSON`` (domain randomization
ranges of the training environment, ``tdcr_twin.sim.twin.RandomizationRanges`` fields; ``{}`` is
``configs/randomization.toml``); ``--set`` applies to every trial. Each trial trains with the
local collector in one Ray Tune trial (``--cpus-per-trial`` CPUs): the parallelism is across
trials, on one machine or a cluster (``--ray-address``).

Metric (the transfer table's, ``bench/studies/transfer.py``): RMSE of the tip-error norm (eq. 16) of
the trial's best actor along ``eval.trajectory`` (eq. 15 unless set) on the nominal twin and on
``--twins`` held-out twins, whose tendon friction (2-4 N) and joint damping (0.25-0.5x or 2-4x)
lie outside the training ranges: the same draws as the transfer table (seed 2024). Tune's
metric: the held-out mean (lower is better).

Writes into ``--out``: ``sweep.json`` (the sweep's definition), ``trials/<trial>/`` (each
trial's ``train_ddpg.py`` run folder and its ``transfer.json``), ``tune/`` (Ray Tune's
experiment state: the ``storage_path``), ``results.csv`` and ``sweep.png`` (one row and one
column of points per trial), and prints the table.

Resuming (``--resume``): Ray Tune restores the experiment from ``tune/`` (finished trials are
kept, unfinished and errored ones run again), and a trial that runs again continues its
training from its own ``checkpoint.pt`` (``train_ddpg.py --resume``) and skips what it has
already written (``summary.json``, ``transfer.json``).
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import re
import sys
import time
from pathlib import Path

from training.collectors import connect_ray
from training.config import DEFAULT_CONFIG, apply_overrides, parse_value, require_ray
from training.threads import one_thread_by_default

METRIC = "heldout_mean_mm"
COLUMNS = ["trial", "seed", "ranges", "hyperparameters", "status", "frames", "episodes", "train_wall_s",
           "nominal_mm", "heldout_mean_mm", "heldout_worst_mm"]


def transfer_metrics(actor_file: Path, robot_name: str, trajectory: str = "eq15", n_twins: int = 20,
                     duration_s: float | None = None) -> dict:
    """The transfer table's RMSE (eq. 16, mm) of the DRL-MTJ actor in ``actor_file`` on the
    nominal twin and on ``n_twins`` held-out twins (``bench/studies/transfer.py``'s draws)."""
    import numpy as np

    from tdcr_twin.control import MTJController
    from tdcr_twin.control.baselines import baseline_params
    from tdcr_twin.control.drl import DRLGainTuner
    from tdcr_twin.tasks.evaluation import held_out_draws, track
    from tdcr_twin.tasks.plants import TwinPlant
    from tdcr_twin.robot import load
    from tdcr_twin.tasks.trajectories import load as load_trajectory
    from tdcr_twin.sim.twin import Twin

    robot = load(robot_name)
    traj = load_trajectory(trajectory)  # eq15, eq17 or a CSV file, as train_ddpg.py's eval.trajectory
    twin = Twin(robot)
    draws = held_out_draws(robot.n_tendons, n_twins)  # the transfer table's

    def rmse_mm() -> float:
        try:
            res = track(MTJController(robot, baseline_params()), DRLGainTuner.load(actor_file), TwinPlant(twin),
                        traj, duration_s=duration_s)
        except Exception as exc:  # a failed run counts, as in the transfer table
            print(f"  run failed: {type(exc).__name__}: {exc}", file=sys.stderr)
            return float("inf")
        return float(res.metrics["rmse_m"]["norm"] * 1e3)

    twin.nominal()
    nominal = rmse_mm()
    held = []
    for d in draws:
        twin.set_parameters(**d)
        held.append(rmse_mm())
    twin.nominal()
    held = np.array(held) if held else np.array([float("nan")])
    return {"nominal_mm": nominal, "heldout_mean_mm": float(held.mean()), "heldout_worst_mm": float(held.max())}


def trial_name(config: dict) -> str:
    """A name made from the trial's settings alone (the same after a restore)."""
    parts = [f"seed{config['seed']}", config["ranges"]] + [f"{k.split('.')[-1]}={v}" for k, v in
                                                           sorted(config["hp"].items())]
    return re.sub(r"[^A-Za-z0-9_.=+-]", "", "_".join(str(p) for p in parts))


def trial_overrides(config: dict) -> list[str]:
    """``train_ddpg.py --set`` items of a trial: the sweep's, its hyperparameters, its ranges."""
    sets = list(config["base_set"]) + [f"{k}={json.dumps(v)}" for k, v in sorted(config["hp"].items())]
    ranges = config["ranges_table"][config["ranges"]]
    if ranges:
        sets.append(f"env.ranges={json.dumps(ranges)}")
    return sets


def run_trial(config: dict) -> None:
    """One Tune trial: train (or continue a run that was cut short), evaluate, report."""
    import torch
    from ray import tune

    from training.train_ddpg import main as train

    torch.set_num_threads(1)
    run = Path(config["trials_dir"]) / trial_name(config)
    result = run / "transfer.json"
    if not result.exists():
        if not (run / "summary.json").exists():
            common = ["--out", str(run), "--no-progress"]
            if (run / "checkpoint.pt").exists():
                code = train([*common, "--resume"])
            else:
                sets = [a for s in trial_overrides(config) for a in ("--set", s)]
                code = train([*common, "--seed", str(config["seed"]), *sets])
            if code != 0:
                raise RuntimeError(f"train_ddpg.py exited with {code} in {run}")
        summary = json.loads((run / "summary.json").read_text())
        cfg = json.loads((run / "config.json").read_text())
        metrics = transfer_metrics(run / "actor_best.npz", cfg["env"]["robot"], cfg["eval"].get("trajectory", "eq15"),
                                   config["twins"], config["eval_duration_s"])
        metrics.update(frames=summary["frames"], episodes=summary["episodes"], train_wall_s=summary["wall_s"])
        result.write_text(json.dumps(metrics, indent=2))
    tune.report(json.loads(result.read_text()))


def parse_grid(items: list[str]) -> dict:
    grid = {}
    for item in items:
        key, sep, values = item.partition("=")
        values = parse_value(values) if sep else None
        if not isinstance(values, list) or not values:
            raise SystemExit(f"--grid needs group.key=[v1, v2, ...] (a JSON list), got {item!r}")
        apply_overrides(DEFAULT_CONFIG, [f"{key}={json.dumps(v)}" for v in values])  # unknown keys fail here
        grid[key] = values
    return grid


def parse_ranges(items: list[str]) -> dict:
    from tdcr_twin.sim.twin import RandomizationRanges

    table = {}
    for item in items or ["training={}"]:
        name, sep, text = item.partition("=")
        ranges = parse_value(text) if sep else None
        if not name or not re.fullmatch(r"[A-Za-z0-9_-]+", name) or not isinstance(ranges, dict):
            raise SystemExit(f"--ranges needs NAME=JSON object of [low, high] pairs, got {item!r}")
        try:
            RandomizationRanges.from_dict(ranges)
        except ValueError as exc:
            raise SystemExit(f"--ranges {name}: {exc}") from exc
        table[name] = ranges
    return table


def write_table(rows: list[dict], out: Path) -> Path:
    path = out / "results.csv"
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, COLUMNS)
        w.writeheader()
        w.writerows(rows)
    return path


def print_table(rows: list[dict]) -> None:
    print(f"{'trial':<44} {'status':<10} {'frames':>7} {'episodes':>8} {'nominal':>9} {'held-out mean':>14} "
          f"{'held-out worst':>15}")

    def mm(v):
        return f"{v:7.2f}mm" if isinstance(v, float) else f"{'-':>9}"

    for r in rows:
        print(f"{r['trial']:<44} {r['status']:<10} {r['frames']!s:>7} {r['episodes']!s:>8} {mm(r['nominal_mm']):>9} "
              f"{mm(r['heldout_mean_mm']):>14} {mm(r['heldout_worst_mm']):>15}")


def plot(rows: list[dict], out: Path) -> Path:
    """Held-out mean and nominal RMSE per setting (ranges and hyperparameters), one point per seed."""

    from tdcr_twin.plots import subplots

    settings = sorted({(r["ranges"], r["hyperparameters"]) for r in rows})
    fig, ax = subplots(figsize=(max(6.0, 1.2 * len(settings) + 2), 4.5), constrained_layout=True)
    for i, s in enumerate(settings):
        mine = [r for r in rows if (r["ranges"], r["hyperparameters"]) == s and isinstance(r["heldout_mean_mm"], float)]
        for j, (key, marker, label) in enumerate((("heldout_mean_mm", "o", "held-out twins, mean"),
                                                  ("nominal_mm", "s", "nominal twin"))):
            ys = [r[key] for r in mine]
            xs = [i + (j - 0.5) * 0.2] * len(ys)
            ax.scatter(xs, ys, marker=marker, color=f"C{j}", label=label if i == 0 else None, zorder=3)
            if ys:
                ax.hlines(sum(ys) / len(ys), xs[0] - 0.08, xs[0] + 0.08, color=f"C{j}", lw=2)
    ax.set_xticks(range(len(settings)), [f"{rg}\n{hp}" for rg, hp in settings], fontsize=8)
    ax.set_ylabel("RMSE of the tip error [mm] (eq. 16)")
    ax.set_title("DDPG sweep: one point per seed, bar = mean over seeds")
    ax.grid(alpha=0.3, axis="y")
    ax.legend()
    fig.savefig(out / "sweep.png", dpi=100)
    return out / "sweep.png"


def rows_from_results(results) -> list[dict]:
    rows = []
    for r in results:
        c = r.config
        m = r.metrics or {}
        row = {"trial": trial_name(c), "seed": c["seed"], "ranges": c["ranges"],
               "hyperparameters": " ".join(f"{k}={v}" for k, v in sorted(c["hp"].items())) or "defaults",
               "status": "error" if r.error else "done"}
        for k in ("frames", "episodes", "train_wall_s", "nominal_mm", "heldout_mean_mm", "heldout_worst_mm"):
            row[k] = m.get(k, "")
        rows.append(row)
    return sorted(rows, key=lambda r: (r["heldout_mean_mm"] if isinstance(r["heldout_mean_mm"], float)
                                       else float("inf"), r["trial"]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="runs/sweep", help="sweep folder")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--grid", action="append", default=[], metavar="group.key=[v1, v2]",
                    help="a train_ddpg.py config key and the values to try (JSON list)")
    ap.add_argument("--ranges", action="append", metavar="NAME={...}",
                    help="named randomization ranges to train with (default: training={} , the configured ones)")
    ap.add_argument("--set", action="append", default=[], metavar="group.key=value", help="for every trial")
    ap.add_argument("--twins", type=int, default=20, help="held-out twins per evaluation")
    ap.add_argument("--eval-duration", type=float, help="evaluate only the first seconds of the path")
    ap.add_argument("--cpus-per-trial", type=float, default=1.0)
    ap.add_argument("--max-concurrent", type=int, default=0, help="0: as many as the CPUs allow")
    ap.add_argument("--ray-address", help="Ray cluster to join (default: a local instance)")
    ap.add_argument("--resume", action="store_true", help="restore the sweep in --out")
    args = ap.parse_args(argv)
    try:
        require_ray()
        from ray import tune
    except ImportError as exc:
        raise SystemExit(f"training/sweep.py: {exc}") from exc

    out = Path(args.out).resolve()
    spec_path = out / "sweep.json"
    if args.resume:
        if not spec_path.exists() or not tune.Tuner.can_restore(str(out / "tune")):
            raise SystemExit(f"--resume: no sweep to restore in {out}")
        spec = json.loads(spec_path.read_text())
    else:
        if spec_path.exists():
            raise SystemExit(f"{out} holds a sweep already: --resume it or choose another --out")
        apply_overrides(DEFAULT_CONFIG, args.set)  # unknown keys fail before any trial starts
        spec = {"seeds": args.seeds, "grid": parse_grid(args.grid), "ranges": parse_ranges(args.ranges),
                "set": args.set, "twins": args.twins, "eval_duration_s": args.eval_duration,
                "cpus_per_trial": args.cpus_per_trial, "max_concurrent": args.max_concurrent}
        out.mkdir(parents=True, exist_ok=True)
        spec_path.write_text(json.dumps(spec, indent=2))
        (out / "command.txt").write_text("python training/sweep.py " + " ".join(
            argv if argv is not None else sys.argv[1:]) + "\n")

    started = connect_ray(args.ray_address)
    t0 = time.perf_counter()
    try:
        trainable = tune.with_resources(run_trial, {"cpu": spec["cpus_per_trial"]})
        if args.resume:
            tuner = tune.Tuner.restore(str(out / "tune"), trainable=trainable, resume_errored=True)
        else:
            space = {"seed": tune.grid_search(spec["seeds"]), "ranges": tune.grid_search(sorted(spec["ranges"])),
                     "hp": {k: tune.grid_search(v) for k, v in spec["grid"].items()},
                     "ranges_table": spec["ranges"], "base_set": spec["set"], "twins": spec["twins"],
                     "eval_duration_s": spec["eval_duration_s"], "trials_dir": str(out / "trials")}
            tuner = tune.Tuner(trainable, param_space=space,
                               tune_config=tune.TuneConfig(metric=METRIC, mode="min",
                                                           max_concurrent_trials=spec["max_concurrent"] or None),
                               run_config=tune.RunConfig(name="tune", storage_path=str(out), verbose=1))
        results = tuner.fit()
    finally:
        if started:
            require_ray().shutdown()
    rows = rows_from_results(results)
    n_trials = len(spec["seeds"]) * len(spec["ranges"]) * len(list(itertools.product(*spec["grid"].values())))
    if len(rows) != n_trials:
        print(f"{len(rows)} of {n_trials} trials reported", file=sys.stderr)
    print_table(rows)
    print(f"table {write_table(rows, out)}, plot {plot(rows, out)}; sweep wall time {time.perf_counter() - t0:.1f} s")
    return 0 if all(r["status"] == "done" for r in rows) else 1


if __name__ == "__main__":
    one_thread_by_default()
    raise SystemExit(main())
