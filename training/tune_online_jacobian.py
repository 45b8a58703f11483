"""Tuning of the model-less peer, the online-Jacobian controller, on the training path generator
and a validation family, as the compliance law's baselines are (issue 26, deliverable 4).

    OMP_NUM_THREADS=1 .venv/bin/python training/tune_online_jacobian.py --robot default --plant twin \\
        [--family robust] [--twins 3] [--paths 4] [--val-paths 3] [--evals 40] [--out runs/oj] [--install]
    .venv/bin/python training/tune_online_jacobian.py --install-from runs/oj/online_jacobian_default_twin.json

The same sets as ``tune_compliance.py`` (its ``PlantSet``, ``robust_family``, cost and gain margin):
``benchmark.training_paths`` of ``--seed`` on the family of ``--seed`` to search on, those of
``--seed + 1`` to select on; never eq. 15, eq. 17 or a benchmark path.

0. The start: the arm's installed compliance-law fixed gains (the same units; tuned on the same
   paths) times the one of ``--start-scales`` the validation family picks (the fewest pre-rolls
   not settled, then the lowest cost; that law's gains lean on its tendon damping, which this
   controller does not have: `long`'s 481 N s/m); then, at it, the initialization
   (``OnlineJacobianParams.init``, ``--inits``), picked the same way.
1. Nelder-Mead on eight log-coordinates: the six gains (x and y sharing theirs; K_D +
   ``tune_baselines.KD_OFFSET_S``), the regressor's lag (``regressor_filter_s``) and the
   prior's weight (``prior_n``), from the start with a 90 ms lag (the twin's step response: two lags of
   about 90 ms) and a 10 N prior, a simplex of a factor 2 per coordinate, ``--evals``.
2. The validation family picks among the search's best, its runner-up and the start.

Every evaluation is appended to ``--out``/online_jacobian_ROBOT_PLANT.json as it finishes.
eq. 15 and eq. 17 are run on the first plant at the end as reports only. ``--install`` writes
the entry into ``tdcr_twin/control/online_jacobian_baselines.json`` (``baselines.make_controller``).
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

from tdcr_twin.control import FixedGains, Gains, OnlineJacobianParams  # noqa: E402
from tdcr_twin.control.baselines import ONLINE_JACOBIAN_FILE, compliance_gains  # noqa: E402
from tdcr_twin.control.online_jacobian import INITS  # noqa: E402
from tdcr_twin.robot import load  # noqa: E402
from tdcr_twin.tasks.trajectories import eq15, eq17  # noqa: E402
from training.tune_baselines import to_gains, to_theta  # noqa: E402
from training.tune_compliance import (PlantSet, Search, Task, candidate_cost, drawn_task, install,  # noqa: E402
                                      run_cost, set_outcome, share, task_header)

# What the searched entry runs with besides its searched coordinates: the rig's 10 ms inner
# period; a rate limit well above what the training paths ask (the twin's eq. 15-like moves
# need 2-3 N per period); probing of two rounds of 0.4 s per tendon (init "probe"); with init
# "compliance" the prior refreshed from the PCC map at the lengths every 0.1 s (init "probe":
# no model, the first estimate stays the prior).
FIXED_PARAMS = {"dt_s": 0.01, "rate_limit_n_s": 500.0, "probe_s": 4.8, "probe_bit_s": 0.2, "probe_n": 1.0,
                "prior_refresh_s": 0.1}
START_LAG_S, START_PRIOR_N = 0.09, 10.0
SEARCHED = ("regressor_filter_s", "prior_n")  # beyond the six log-gains, in this order


def params_of(theta, base: OnlineJacobianParams) -> OnlineJacobianParams:
    """``base`` with the searched parameters of the 8-coordinate ``theta``."""
    return replace(base, **{k: float(np.exp(theta[6 + i])) for i, k in enumerate(SEARCHED)})


def with_init(params: OnlineJacobianParams, init: str) -> OnlineJacobianParams:
    """``params`` with ``init``; the probing init has no model to refresh the prior from."""
    return replace(params, init=init, **({"prior_refresh_s": 0.0} if init == "probe" else {}))


def _tuner(g: Gains):
    return lambda k: FixedGains(g.scaled(k))


def choose(search: Search, task: Task, what: str, choices: dict) -> str:
    """Stage 0: the choice (label -> (gains, params)) the validation family settles most
    pre-rolls with, then the cheapest; saved under ``what``."""
    rows = []
    for label, (g, params) in choices.items():
        cost, unsettled = set_outcome(task.robot, params, _tuner(g), task.val_plants, task.val)
        rows.append((unsettled, cost, label))
        print(f"{what} {label}: validation {cost * 1e3:.2f} mm, {unsettled} pre-rolls not settled", file=sys.stderr,
              flush=True)
    best = min(rows)[2]
    search.save(**{what: {"choices": list(choices), "validation_m": [r[1] for r in rows],
                          "unsettled": [r[0] for r in rows], "chosen": best}})
    return best


def tune(search: Search, task: Task, start: Gains, evals: int) -> tuple[Gains, OnlineJacobianParams, float, int]:
    """Stages 1 and 2: (gains, params, validation cost [m], validation pre-rolls not settled)."""
    robot = task.robot

    def f(theta):
        g, p = to_gains(theta[:6]), params_of(theta, task.params)
        return search.record("search", {"gains": g.as_vector().tolist(), **{k: getattr(p, k) for k in SEARCHED}},
                             candidate_cost(robot, p, _tuner(g), task.plants, task.train))

    theta0 = np.concatenate([to_theta(start.as_vector()[[0, 2, 3, 5, 6, 8]]), np.log([START_LAG_S, START_PRIOR_N])])
    simplex = np.vstack([theta0] + [theta0 + np.log(2.0) * np.eye(8)[i] for i in range(8)])
    minimize(f, theta0, method="Nelder-Mead", options={"maxfev": evals, "initial_simplex": simplex, "xatol": 0.02,
                                                       "fatol": 1e-6})
    ranked = sorted((r for r in search.log if r["stage"] == "search"), key=lambda r: r["cost_m"])
    candidates = [(Gains.from_vector(r["gains"]), replace(task.params, **{k: r[k] for k in SEARCHED}))
                  for r in ranked[:2]] + [(to_gains(theta0[:6]), params_of(theta0, task.params))]
    outcomes = [set_outcome(robot, p, _tuner(g), task.val_plants, task.val) for g, p in candidates]
    best = min(range(len(candidates)), key=lambda i: (outcomes[i][1], outcomes[i][0]))
    g, p = candidates[best]
    search.save(chosen={"gains": g.as_vector().tolist(), **{k: getattr(p, k) for k in SEARCHED},
                        "validation_m": outcomes[best][0], "unsettled": outcomes[best][1],
                        "validation_candidates": [{"gains": c.as_vector().tolist(),
                                                   **{k: getattr(q, k) for k in SEARCHED}, "validation_m": o[0],
                                                   "unsettled": o[1]} for (c, q), o in zip(candidates, outcomes)]})
    return g, p, outcomes[best][0], outcomes[best][1]


def report_runs(task: Task, gains: Gains, params: OnlineJacobianParams) -> dict:
    """eq. 15 and eq. 17 on a fresh first plant (never searched on): run cost [m]."""
    plant_set = PlantSet(task.robot, task.plants.plant, 0, 0, dt_s=params.dt_s)
    return {name: run_cost(task.robot, params, FixedGains(gains), plant_set.make(0, params.dt_s), traj)
            for name, traj in (("eq15", eq15()), ("eq17", eq17()))}


def entry_of(summary: dict) -> dict:
    """The baselines-file entry of a finished search's summary."""
    if "chosen" not in summary:
        raise ValueError("the search is not finished (no chosen result in it)")
    c = summary["chosen"]

    def r4(v):
        return 0.0 if abs(v) < 1e-9 else float(f"{v:.4g}")

    init = summary["init"]["chosen"]
    params = {**summary["fixed_params"], "init": init, **{k: r4(c[k]) for k in SEARCHED},
              **({"prior_refresh_s": 0.0} if init == "probe" and "prior_refresh_s" in summary["fixed_params"] else {})}
    stage0 = {k: summary[k] for k in ("start_scale", "init") if k in summary}
    return {"gains": [r4(v) for v in c["gains"]], "params": params,
            "provenance": {"command": summary["command"], "training_paths": summary["training_paths"],
                           "validation_paths": summary["validation_paths"], "family": summary["family"],
                           "twins": summary["twins"], "validation_m": c["validation_m"],
                           "validation_unsettled": c["unsettled"], **stage0,
                           "report_only": summary.get("report_only", {})}}


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robot", default="default", help="preset name or robot TOML file")
    ap.add_argument("--plant", choices=("pcc", "twin"), help="the plant to tune for (needed unless --install-from)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the training paths and plants (validation: seed + 1)")
    ap.add_argument("--paths", type=int, default=4, help="training paths")
    ap.add_argument("--val-paths", type=int, default=3, help="validation paths")
    ap.add_argument("--twins", type=int, default=3, help="randomized twins besides the nominal one (twin plant)")
    ap.add_argument("--family", choices=("nominal", "robust"), default="robust",
                    help="the twin plant's family (tune_compliance.py --family): robust, cameras 0-150 ms late and "
                         "the training ranges' corners, mean and worst in the cost")
    ap.add_argument("--inits", default=",".join(INITS),
                    help=f"comma-separated, of {', '.join(INITS)}: the initializations stage 0 chooses among")
    ap.add_argument("--start-scales", default="1,0.5,0.25",
                    help="comma-separated factors on the installed compliance-law gains: stage 0 picks the start")
    ap.add_argument("--evals", type=int, default=40, help="Nelder-Mead evaluations")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                    help="processes the runs of a candidate are shared out to")
    ap.add_argument("--out", default="training/results/online_jacobian", help="output folder")
    ap.add_argument("--install", action="store_true", help="write the result into " + ONLINE_JACOBIAN_FILE.name)
    ap.add_argument("--no-report", action="store_true", help="skip the report-only runs along eq. 15 and eq. 17")
    ap.add_argument("--install-from", metavar="JSON", help="no search: install the result of a finished one")
    args = ap.parse_args(argv)
    if args.install_from:
        try:
            args.summary = json.loads(Path(args.install_from).read_text())
            args.entry = entry_of(args.summary)
        except (OSError, ValueError, KeyError) as exc:
            ap.error(f"{args.install_from}: {exc}")
        return args
    if args.plant is None:
        ap.error("--plant pcc|twin is needed")
    args.inits = [v.strip() for v in args.inits.split(",") if v.strip()]
    if not args.inits or any(v not in INITS for v in args.inits):
        ap.error(f"--inits takes {', '.join(INITS)}, comma-separated; got {','.join(args.inits)!r}")
    try:
        args.start_scales = [float(v) for v in args.start_scales.split(",") if v.strip()]
    except ValueError:
        args.start_scales = []
    if not args.start_scales or not all(np.isfinite(k) and k > 0 for k in args.start_scales):
        ap.error("--start-scales takes factors > 0, comma-separated")
    for name in ("paths", "val_paths", "evals", "workers"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be >= 1")
    if args.twins < 0:
        ap.error("--twins must be >= 0")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.install_from:
        print(f"installed {args.summary['robot']} on {args.summary['plant']} into "
              f"{install(args.summary['robot'], args.summary['plant'], args.entry, ONLINE_JACOBIAN_FILE)}")
        return 0
    robot = load(args.robot)
    params = OnlineJacobianParams(**FIXED_PARAMS)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    command = "python training/tune_online_jacobian.py " + " ".join(argv if argv is not None else sys.argv[1:])
    task = drawn_task(robot, params, args)
    share(task, args.workers)
    search = Search(out / f"online_jacobian_{robot.name}_{args.plant}.json",
                    {**task_header(task, args, command), "fixed_params": FIXED_PARAMS})
    installed = compliance_gains(robot.name, args.plant)
    params = params_of(np.concatenate([np.zeros(6), np.log([START_LAG_S, START_PRIOR_N])]), params)
    scale = float(choose(search, task, "start_scale", {f"{k:g}": (installed.scaled(k), params)
                                                         for k in args.start_scales}))
    start = installed.scaled(scale)
    init = choose(search, task, "init", {i: (start, with_init(params, i)) for i in args.inits})
    task = replace(task, params=with_init(params, init))
    gains, params, val, unsettled = tune(search, task, start, args.evals)
    report = {} if args.no_report else report_runs(task, gains, params)
    share(task, 1)
    search.save(report_only=report, wall_s=time.perf_counter() - search.t0)
    print(f"gains {np.round(gains.as_vector(), 4).tolist()}, init {params.init}, "
          + ", ".join(f"{k} {getattr(params, k):.4g}" for k in SEARCHED)
          + f": validation {val * 1e3:.2f} mm, {unsettled} pre-rolls not settled\nreport only (not searched on): "
          + ", ".join(f"{k} {v * 1e3:.2f} mm" for k, v in report.items())
          + f"\n{len(search.log)} evaluations in {time.perf_counter() - search.t0:.0f} s; wrote {search.path}")
    if args.install:
        print(f"installed into {install(robot.name, args.plant, entry_of(search.header), ONLINE_JACOBIAN_FILE)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
