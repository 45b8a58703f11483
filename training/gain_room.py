"""The room a plant-aware gain tuner has (issue 27, deliverable 1): fixed gains searched for each
plant alone against the one robust set, on validation plants and paths.

    OMP_NUM_THREADS=1 .venv/bin/python training/gain_room.py --robot default [--evals 24] [--outside 2]
        [--workers 2] [--out training/results/room]
    .venv/bin/python training/gain_room.py --summary training/results/room/room_default.json
    OMP_NUM_THREADS=1 .venv/bin/python training/gain_room.py --cross training/results/room/room_default.json

A tuner that knew the plant it runs on could do at best what gains searched for that plant do.
For every plant of the compliance baselines' validation family (``tune_compliance.robust_family``
of seed ``--seed + 1``: the nominal twin, a USB camera, a 150 ms camera, ``--twins`` twins of
the training ranges with cameras 0-120 ms late, the ranges' two hardest corners) and
``--outside`` twins outside the training ranges (``evaluation.held_out_draws`` of a seed of
their own, cameras 0-120 ms late): Nelder-Mead on the six log-gains of the compliance law's
fixed gains (``tune_baselines.to_gains``), from the arm's installed robust set, on that plant
alone, scored by the mean run cost (``tune_compliance.run_outcome``: the RMSE, a pre-roll that
did not settle adds its distance, a failed run 200 mm) over the ``--paths`` training paths of
``--seed`` (no gain margin: the bound of what knowing the plant buys). Both sets are then
run along the ``--val-paths`` validation paths of ``--seed + 1`` on that plant: the room is
how much lower the plant's own gains' mean cost is than the robust set's. Nothing here sees
eq. 15, eq. 17 or a benchmark path.

Every plant's result is appended to ``--out``/room_ROBOT.json as it finishes (a rerun skips
the plants already there); ``--summary`` prints the table of a file.

A plant's own gains may simply be better gains for every plant (the robust set keeps a 1.5x
gain margin the per-plant searches do not): ``--cross`` runs every plant's own gains on every
other plant's validation paths and adds the matrix to the record. Its table separates the two:
the best one set for all plants (the searched set with the lowest mean over the plants, chosen
on validation: generous to one set) against each plant's own, i.e. what knowing the plant buys
beyond retuning; room_ROBOT.png beside the record draws the three per plant.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

from training.threads import one_thread_by_default

if __name__ == "__main__":  # run as a script (not imported): before NumPy loads
    one_thread_by_default()

import numpy as np  # noqa: E402
from scipy.optimize import minimize  # noqa: E402

from tdcr_twin.control import FixedGains, Gains  # noqa: E402
from tdcr_twin.control.baselines import make_controller  # noqa: E402
from tdcr_twin.robot import load  # noqa: E402
from tdcr_twin.sim.model import ModelOptions  # noqa: E402
from tdcr_twin.sim.twin import Twin  # noqa: E402
from tdcr_twin.tasks.benchmark import training_paths  # noqa: E402
from tdcr_twin.tasks.camera import CameraModel  # noqa: E402
from tdcr_twin.tasks.evaluation import held_out_draws  # noqa: E402
from tdcr_twin.tasks.plants import PlantVariant  # noqa: E402
from training.tune_baselines import to_gains, to_theta  # noqa: E402
from training.tune_compliance import DAMPING_OFFSET_N_S_M, run_outcome, robust_family  # noqa: E402

OUTSIDE_SEED = 2027  # the outside twins' draws: not the transfer table's nor the robustness bench's
SIMPLEX_STEP = np.log(2.0)  # the first simplex: each log-gain a factor 2 from the start
KNOBS = ("gains", "gains+tension")
TENSION_KEYS = ("tendon_damping_n_s_m", "friction_compensation_max_n")  # "gains+tension"'s two terms


def tension_theta(params) -> np.ndarray:
    """The log-coordinates of the two tension terms ``--knobs gains+tension`` searches: the
    tendon damping (+ ``tune_compliance.DAMPING_OFFSET_N_S_M``, so that 0 is reachable) and the
    friction compensation's ceiling (the adaptation's upper bound: how much Coulomb friction a
    tendon is compensated for)."""
    return np.log([params.tendon_damping_n_s_m + DAMPING_OFFSET_N_S_M, params.friction_compensation_max_n])


def with_tension(params, theta2):
    """``params`` with the tension terms of ``tension_theta``'s coordinates (the friction
    compensation's start kept at most its ceiling)."""
    c = float(max(np.exp(theta2[0]) - DAMPING_OFFSET_N_S_M, 0.0))
    f_max = float(np.exp(theta2[1]))
    return replace(params, tendon_damping_n_s_m=c, friction_compensation_max_n=f_max,
                   friction_compensation_n=min(params.friction_compensation_n, f_max))


def plants(robot, args) -> list[PlantVariant]:
    """The validation family (seed + 1) and the ``--outside`` twins."""
    family = robust_family(robot, args.twins, args.seed + 1)
    rng = np.random.default_rng([OUTSIDE_SEED, 1])
    for k, drawn in enumerate(held_out_draws(robot.n_tendons, args.outside, seed=OUTSIDE_SEED)):
        latency = float(rng.uniform(0.0, 0.12))
        family.append(PlantVariant(f"outside {k}", camera=CameraModel(latency_s=latency, jitter_s=0.01, fps=30.0,
                                                                       noise_m=0.0005), twin_parameters=drawn,
                                   seed=OUTSIDE_SEED + k))
    return family


def mean_cost(robot, params, gains, variant: PlantVariant, twin: Twin, paths) -> tuple[float, int, list]:
    """Mean run cost [m] of ``gains`` over ``paths`` on a fresh ``variant`` plant for each, the
    pre-rolls that did not settle, and the run costs."""
    runs = [run_outcome(robot, params, FixedGains(gains), variant.make(robot, "twin", dt_s=params.dt_s, twin=twin), p)
            for p in paths]
    costs = [c for c, _ in runs]
    return float(np.mean(costs)), sum(not ok for _, ok in runs), costs


_JOB: dict = {}  # what the forked workers inherit (paths are closures, twins MuJoCo objects: neither pickles)


def search_plant(i: int) -> dict:
    """The search on plant ``i`` and both sets on its validation paths."""
    robot, params, start, variants, train, val, evals, knobs = (_JOB[k] for k in (
        "robot", "params", "start", "variants", "train", "val", "evals", "knobs"))
    variant, t0 = variants[i], time.perf_counter()
    twin = Twin(robot, ModelOptions().for_period(params.dt_s))
    log = []

    def decode(theta):  # (gains, law parameters) of a point of the search
        return to_gains(theta[:6]), (with_tension(params, theta[6:]) if knobs == "gains+tension" else params)

    def f(theta):
        gains, p = decode(theta)
        cost = mean_cost(robot, p, gains, variant, twin, train)[0]
        log.append((cost, theta.tolist()))
        return cost

    theta0 = to_theta(start.as_vector()[[0, 2, 3, 5, 6, 8]])
    if knobs == "gains+tension":
        theta0 = np.r_[theta0, tension_theta(params)]
    n = len(theta0)
    simplex = np.vstack([theta0] + [theta0 + SIMPLEX_STEP * np.eye(n)[k] for k in range(n)])
    minimize(f, theta0, method="Nelder-Mead", options={"maxfev": evals, "initial_simplex": simplex, "xatol": 0.02,
                                                       "fatol": 1e-6})
    best_cost, best_theta = min(log)
    own, own_params = decode(np.array(best_theta))
    robust_val, robust_unsettled, robust_runs = mean_cost(robot, params, start, variant, twin, val)
    own_val, own_unsettled, own_runs = mean_cost(robot, own_params, own, variant, twin, val)
    out = {"plant": variant.name, "index": i, "train_robust_m": log[0][0], "train_own_m": best_cost,
           "robust_m": robust_val, "own_m": own_val, "robust_unsettled": robust_unsettled,
           "own_unsettled": own_unsettled, "robust_runs_m": robust_runs, "own_runs_m": own_runs,
           "robust_gains": start.as_vector().tolist(), "own_gains": own.as_vector().tolist(), "evals": len(log),
           "wall_s": time.perf_counter() - t0}
    if knobs == "gains+tension":
        out["robust_params"] = {k: getattr(params, k) for k in TENSION_KEYS}
        out["own_params"] = {k: getattr(own_params, k) for k in TENSION_KEYS}
    return out


def own_law(params, row: dict):
    """A record row's own law parameters: ``params`` with its searched tension terms, if any."""
    if "own_params" not in row:
        return params
    return replace(params, **row["own_params"],
                   friction_compensation_n=min(params.friction_compensation_n,
                                               row["own_params"]["friction_compensation_max_n"]))


def cross_row(i: int) -> list:
    """Validation costs on plant ``i`` of every plant's own gains (its own: from the record)."""
    robot, params, variants, val, record = (_JOB[k] for k in ("robot", "params", "variants", "val", "record"))
    rows = sorted(record["plants"], key=lambda r: r["index"])
    twin = Twin(robot, ModelOptions().for_period(params.dt_s))
    variant = variants[rows[i]["index"]]
    return [rows[i]["own_m"] if j == i else
            mean_cost(robot, own_law(params, r), Gains.from_vector(np.asarray(r["own_gains"], dtype=float)), variant,
                      twin, val)[0]
            for j, r in enumerate(rows)]


def cross_matrix(record: dict) -> tuple[list, np.ndarray, int]:
    """A ``--cross`` record's plants in index order, its matrix C [mm] (C[i, j]: plant j's gains
    on plant i) and the column of the best one set (the lowest mean over the plants)."""
    C = np.asarray(record["cross_m"]) * 1e3
    return sorted(record["plants"], key=lambda r: r["index"]), C, int(np.argmin(C.mean(axis=0)))


def cross_table(record: dict) -> str:
    """Plant-aware against one set for all (``--cross``): per plant the robust set, the best one
    set of the searched ones, and its own gains."""
    rows, C, j_best = cross_matrix(record)
    lines = [f"plant-aware against one set on `{record['robot']}`: validation cost [mm]; one set = plant "
             f"{rows[j_best]['plant']!r}'s gains on every plant (the searched set with the lowest mean)",
             f"{'plant':<28} {'robust':>8} {'one set':>8} {'own':>8}  {'own vs one set':>14}"]
    for i, r in enumerate(rows):
        lines.append(f"{r['plant']:<28} {r['robust_m'] * 1e3:8.2f} {C[i, j_best]:8.2f} {C[i, i]:8.2f}  "
                     f"{100 * (1 - C[i, i] / C[i, j_best]):13.0f}%")
    robust, one, own = np.mean([r["robust_m"] for r in rows]) * 1e3, C[:, j_best].mean(), np.trace(C) / len(rows)
    lines.append(f"{'mean':<28} {robust:8.2f} {one:8.2f} {own:8.2f}  {100 * (1 - own / one):13.0f}%   "
                 f"(one set vs robust {100 * (1 - one / robust):.0f} %; the best of the {len(rows)} sets per plant: "
                 f"{C.min(axis=1).mean():.2f} mm)")
    return "\n".join(lines)


def plot(record: dict, path) -> None:
    """Per plant the validation cost of the robust set, the best one set and the plant's own
    gains (bars), from a record with its ``--cross`` matrix."""
    from tdcr_twin.plots import subplots

    rows, C, j_best = cross_matrix(record)
    bars = (("robust set (installed)", [r["robust_m"] * 1e3 for r in rows]),
            (f"one set for all ({rows[j_best]['plant']}'s)", C[:, j_best]), ("the plant's own", np.diag(C)))
    fig, ax = subplots(figsize=(9, 4), constrained_layout=True)
    x = np.arange(len(rows))
    for k, (label, v) in enumerate(bars):
        ax.bar(x + (k - 1) * 0.27, v, width=0.27, label=label)
    ax.set_xticks(x, [r["plant"] for r in rows], rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("validation cost [mm]")
    ax.set_title(f"`{record['robot']}`: fixed gains searched per plant ({record['evals']} evaluations) "
                 f"on validation paths", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    fig.savefig(path, dpi=110)


def table(record: dict) -> str:
    """The room table of a record (``--summary``)."""
    rows = sorted(record["plants"], key=lambda r: r["index"])
    what = "fixed gains and tension terms" if record.get("knobs") == "gains+tension" else "fixed gains"
    lines = [f"the room on `{record['robot']}`: {what} searched per plant ({record['evals']} evaluations on "
             f"{len(record['training_paths'])} training paths) against the robust set, mean cost over "
             f"{len(record['validation_paths'])} validation paths [mm]",
             f"{'plant':<28} {'robust':>8} {'own':>8} {'room':>6}  {'not settled':>11}  largest gain ratio"]
    for r in rows:
        own, rob = np.asarray(r["own_gains"]), np.asarray(r["robust_gains"])
        both = (own > 0) & (rob > 0)
        ratio = own[both] / rob[both]
        big = f"{float(np.max(np.maximum(ratio, 1 / ratio))):.1f}x" if ratio.size else "-"
        zeroed = int(np.sum((own == 0) & (rob > 0)))
        big += f", {zeroed} set to 0" if zeroed else ""
        if "own_params" in r:  # the searched tension terms
            rp, op = r["robust_params"], r["own_params"]
            big += (f"; damping {rp['tendon_damping_n_s_m']:.0f} -> {op['tendon_damping_n_s_m']:.0f} N s/m, friction "
                    f"ceiling {rp['friction_compensation_max_n']:.2f} -> {op['friction_compensation_max_n']:.2f} N")
        lines.append(f"{r['plant']:<28} {r['robust_m'] * 1e3:8.2f} {r['own_m'] * 1e3:8.2f} "
                     f"{100 * (1 - r['own_m'] / r['robust_m']):5.0f}%  {r['robust_unsettled']:>5} / {r['own_unsettled']:<4} "
                     f" {big}")
    if rows:
        robust, own = np.mean([r["robust_m"] for r in rows]), np.mean([r["own_m"] for r in rows])
        better = sum(r["own_m"] < 0.8 * r["robust_m"] for r in rows)
        lines.append(f"{'mean':<28} {robust * 1e3:8.2f} {own * 1e3:8.2f} {100 * (1 - own / robust):5.0f}%  "
                     f"({better} of {len(rows)} plants at least 20 % lower with their own gains)")
    return "\n".join(lines)


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robot", default="default", help="preset name or robot TOML file")
    ap.add_argument("--seed", type=int, default=0, help="the training paths' seed (validation: seed + 1)")
    ap.add_argument("--paths", type=int, default=4, help="training paths each plant's search runs")
    ap.add_argument("--val-paths", type=int, default=3, help="validation paths")
    ap.add_argument("--twins", type=int, default=3, help="twins of the training ranges in the validation family")
    ap.add_argument("--outside", type=int, default=2, help="twins outside the training ranges besides them")
    ap.add_argument("--evals", type=int, default=24, help="Nelder-Mead evaluations per plant")
    ap.add_argument("--knobs", choices=KNOBS, default="gains",
                    help="what each plant's search sets: the six gains, or also the two tension terms "
                         "(tendon damping, friction compensation ceiling)")
    ap.add_argument("--plants", help="only these plant indices (comma-separated; default: all)")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="plants searched at once")
    ap.add_argument("--out", default="training/results/room", help="output folder")
    ap.add_argument("--summary", metavar="JSON", help="print the table of a finished (or partial) record (and redraw its picture, with --cross done)")
    ap.add_argument("--cross", metavar="JSON", help="run every plant's own gains on every plant of a finished record")
    args = ap.parse_args(argv)
    if args.summary or args.cross:
        if args.workers < 1:
            ap.error("--workers must be >= 1")
        return args
    for name in ("paths", "val_paths", "evals", "workers"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be >= 1")
    if args.twins < 0 or args.outside < 0:
        ap.error("--twins and --outside must be >= 0")
    if args.plants is not None:
        try:
            args.plants = sorted({int(v) for v in args.plants.split(",") if v.strip()})
        except ValueError:
            ap.error(f"--plants takes plant indices, comma-separated; got {args.plants!r}")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.summary:
        try:
            record = json.loads(Path(args.summary).read_text())
            print(table(record))
            if "cross_m" in record:
                print(cross_table(record))
                plot(record, Path(args.summary).with_suffix(".png"))
        except (OSError, ValueError, KeyError) as exc:
            print(f"error: {args.summary}: {exc}", file=sys.stderr)
            return 2
        return 0
    if args.cross:
        return cross(args)
    robot = load(args.robot)
    tuner, params = make_controller("fixed", robot.name, "twin")
    start = tuner.gains(None, None)
    variants = plants(robot, args)
    wanted = args.plants if args.plants is not None else list(range(len(variants)))
    if any(i >= len(variants) for i in wanted):
        print(f"error: --plants: there are {len(variants)} plants (0-{len(variants) - 1})", file=sys.stderr)
        return 2
    print(f"drawing {args.paths} training and {args.val_paths} validation paths ...", file=sys.stderr, flush=True)
    train = training_paths(robot, np.random.default_rng(args.seed), args.paths)
    val = training_paths(robot, np.random.default_rng(args.seed + 1), args.val_paths)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"room_{robot.name}.json"
    header = {"robot": robot.name, "seed": args.seed, "evals": args.evals, "knobs": args.knobs,
              "training_paths": [p.name for p in train],
              "validation_paths": [p.name for p in val], "plant_names": [v.name for v in variants]}
    record = json.loads(path.read_text()) if path.exists() else {**header, "plants": []}
    if {k: record.get(k, "gains" if k == "knobs" else None) for k in header} != header:
        print(f"error: {path} holds a search with other options; move it or give another --out", file=sys.stderr)
        return 2
    todo = [i for i in wanted if i not in {r["index"] for r in record["plants"]}]
    _JOB.update(robot=robot, params=params, start=start, variants=variants, train=train, val=val, evals=args.evals,
                knobs=args.knobs)
    t0 = time.perf_counter()
    if args.workers > 1 and len(todo) > 1:
        import multiprocessing

        pool = multiprocessing.get_context("fork").Pool(min(args.workers, len(todo)))
        results = pool.imap_unordered(search_plant, todo)
    else:
        pool, results = None, map(search_plant, todo)
    try:
        for r in results:
            record["plants"].append(r)
            path.write_text(json.dumps(record, indent=1))
            print(f"{r['plant']}: robust {r['robust_m'] * 1e3:.2f} mm, own {r['own_m'] * 1e3:.2f} mm on validation "
                  f"({len(record['plants'])} of {len(variants)} plants, {time.perf_counter() - t0:.0f} s)",
                  file=sys.stderr, flush=True)
    finally:
        if pool is not None:
            pool.terminate()
    print(table(record))
    print(f"wrote {path}")
    return 0


def cross(args) -> int:
    """``--cross``: the matrix of every plant's own gains on every plant, into the record."""
    path = Path(args.cross)
    try:
        record = json.loads(path.read_text())
        robot = load(record["robot"])
    except (OSError, ValueError, KeyError) as exc:
        print(f"error: {path}: {exc}", file=sys.stderr)
        return 2
    if len(record["plants"]) != len(record["plant_names"]):
        print(f"error: {path} is not finished ({len(record['plants'])} of {len(record['plant_names'])} plants)",
              file=sys.stderr)
        return 2
    _, params = make_controller("fixed", robot.name, "twin")
    args.seed = record["seed"]
    variants = plants(robot, args)
    if [v.name for v in variants] != record["plant_names"]:
        print(f"error: {path} was searched on other plants (give the same --twins and --outside)", file=sys.stderr)
        return 2
    val = training_paths(robot, np.random.default_rng(record["seed"] + 1), len(record["validation_paths"]))
    if [p.name for p in val] != record["validation_paths"]:
        print(f"error: {path}: the validation paths differ from the record's", file=sys.stderr)
        return 2
    _JOB.update(robot=robot, params=params, variants=variants, val=val, record=record)
    n, t0 = len(record["plants"]), time.perf_counter()
    if args.workers > 1:
        import multiprocessing

        with multiprocessing.get_context("fork").Pool(min(args.workers, n)) as pool:
            rows = pool.map(cross_row, range(n))
    else:
        rows = []
        for i in range(n):
            rows.append(cross_row(i))
            print(f"cross: {i + 1} of {n} plants, {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    record["cross_m"] = rows
    path.write_text(json.dumps(record, indent=1))
    print(cross_table(record))
    png = path.with_suffix(".png")
    plot(record, png)
    print(f"wrote the matrix into {path} and {png} ({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
