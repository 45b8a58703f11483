"""Workspace benchmark of the controllers: seeded reachable targets over the whole workspace,
each reached from the straight arm and from another target and held, and a public set of
tracking paths over the workspace (tdcr_twin.tasks.benchmark), per arm, plant and controller.

    OMP_NUM_THREADS=1 .venv/bin/python -m bench.studies.workspace_control     # both arms, both plants
    OMP_NUM_THREADS=1 .venv/bin/python -m bench.studies.workspace_control --plants pcc --arms long \
        --controllers fixed,fixed-compliance
    OMP_NUM_THREADS=1 .venv/bin/python -m bench.studies.workspace_control --quick   # a smoke test

Per arm, plant and controller: targets held (final error <= 2 mm after a 3 s move and a 4 s
hold, over both runs of every target), median and largest final error, median settling time,
runs that did not track (evaluation.track's verdict: diverged, saturated, pre-roll timed out;
hold runs and paths), targets missed after a move whose straight line leaves the workspace
under the working limit (the line between two targets can cross the inside of the workspace
shell, see tdcr_twin.tasks.benchmark.benchmark_paths), RMSE over the paths (median and largest), tension range, wall time and
peak memory; then the RMSE of every path. Writes workspace_ARM_PLANT.png (final error over
the workspace, top and side views, one column per controller) and results.json into --out.
Target (issue 15): every controller holds >= 95 % of the targets, no run unstable on a path.
"""

import json
import sys
import time
from pathlib import Path

import numpy as np

from bench.common import QUICK_SLOTS, Bench, parser, peak_mib
from tdcr_twin.pcc.statics import PCCStatics
from tdcr_twin.robot import preset
from tdcr_twin.tasks.benchmark import (BENCHMARK_PATH_SLOTS, CONTROLLER_SPECS, HELD_TOL_M, benchmark_paths,
                                       benchmark_targets, hold_run, path_run, plot_workspace)
from tdcr_twin.tasks.trajectories import UnreachablePathError, check_reachable, point_to_point


def progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def move_reachable(robot, start, target) -> bool:
    """Whether the straight minimum-jerk move from start to target stays in the workspace
    under the working limit (9 samples): between two targets on the workspace shell the line
    can cross its inside, which needs more tension than the arm may take."""
    move = point_to_point(np.array([start, target]), dwell_s=0.0)
    try:
        check_reachable(move, PCCStatics(robot), max_tension_n=robot.tendons.working_limit_n, samples=9)
    except UnreachablePathError:
        return False
    return True


def summarize(holds: list, paths: list) -> dict:
    final = np.array([h["final_error_m"] for h in holds])
    settle = np.array([h["settling_s"] for h in holds])
    rmse = np.array([p["rmse_m"] for p in paths])
    runs = holds + paths
    return {
        "held": int(sum(h["held"] for h in holds)), "hold_runs": len(holds),
        "final_median_m": float(np.median(final)) if len(final) else float("nan"),
        "final_max_m": float(final.max()) if len(final) else float("nan"),
        "settling_median_s": float(np.median(settle)) if len(settle) else float("nan"),
        "untracked_holds": int(sum(not h["tracked"] for h in holds)),
        "missed_on_unreachable_moves": int(sum(not h["held"] and not h["move_reachable"] for h in holds)),
        "untracked_paths": int(sum(not p["tracked"] for p in paths)),
        "path_rmse_median_m": float(np.median(rmse)) if len(rmse) else float("nan"),
        "path_rmse_max_m": float(rmse.max()) if len(rmse) else float("nan"),
        "tension_min_n": float(min((r["tension_min_n"] for r in runs), default=float("nan"))),
        "tension_max_n": float(max((r["tension_max_n"] for r in runs), default=float("nan"))),
    }


def mm(x: float) -> str:
    return "inf" if not np.isfinite(x) else f"{x * 1e3:.1f}"


def main(argv=None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--arms", default="default,long", help="comma-separated built-in arms (default: default,long)")
    ap.add_argument("--plants", default="pcc,twin", help="comma-separated plants: pcc, twin (default: both)")
    defaults = ",".join(c for c in CONTROLLER_SPECS if c != "drl-compliance")  # that one needs a shipped actor per plant
    ap.add_argument("--controllers", default=defaults,
                    help=f"comma-separated controllers of tdcr_twin.tasks.benchmark.CONTROLLER_SPECS "
                         f"(default: {defaults}; drl-compliance: the actor shipped for the plant)")
    ap.add_argument("--n-targets", type=int, default=24, help="targets per arm (default: 24)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the targets and paths (default: 0)")
    ap.add_argument("--no-paths", action="store_true", help="hold runs only")
    ap.add_argument("--quick", action="store_true", help="3 targets and 2 fast paths per arm: a smoke test")
    ap.add_argument("--out", default="runs/workspace_control", help="output folder (default: runs/workspace_control)")
    args = ap.parse_args(argv)
    arms = [a for a in args.arms.split(",") if a]
    plants = [p for p in args.plants.split(",") if p]
    controllers = [c for c in args.controllers.split(",") if c]
    for p in plants:
        if p not in ("pcc", "twin"):
            ap.error(f"unknown plant {p!r}; available: pcc, twin")
    for c in controllers:
        if c not in CONTROLLER_SPECS:
            ap.error(f"unknown controller {c!r}; available: {', '.join(CONTROLLER_SPECS)}")
    n_targets = 3 if args.quick else args.n_targets
    if n_targets < 2:
        ap.error("--n-targets must be >= 2 (every target is also reached from another one)")
    slots = QUICK_SLOTS if args.quick else BENCHMARK_PATH_SLOTS
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with Bench("workspace_control", args):
        run(args, arms, plants, controllers, n_targets, slots, out)
    return 0


def run(args, arms, plants, controllers, n_targets: int, slots, out: Path) -> None:
    """The runs, pictures, results.json and the tables (see the module docstring)."""
    record = {"config": {"arms": arms, "plants": plants, "controllers": controllers, "n_targets": n_targets,
                         "seed": args.seed, "quick": args.quick, "paths": not args.no_paths,
                         "held_tol_m": HELD_TOL_M}, "arms": {}}
    rows, path_rows = [], []
    for arm in arms:
        robot = preset(arm)
        t0 = time.perf_counter()
        targets = benchmark_targets(robot, np.random.default_rng(args.seed), n_targets)
        paths = [] if args.no_paths else benchmark_paths(robot, np.random.default_rng(args.seed), slots=slots)
        straight = np.array([0.0, 0.0, robot.total_length_m])
        reachable_moves = {(i, label): move_reachable(robot, start, t.tip_m) for i, t in enumerate(targets)
                           for start, label in ((straight, "straight"), (targets[i - 1].tip_m, "target"))}
        progress(f"{arm}: {len(targets)} targets, {len(paths)} paths, {sum(reachable_moves.values())} of "
                 f"{len(reachable_moves)} moves to them reachable ({time.perf_counter() - t0:.1f} s)")
        arm_rec = record["arms"][arm] = {
            "targets": [t.as_dict() for t in targets],
            "paths": [{"name": p.name, "duration_s": p.duration_s,
                       "mean_speed_m_s": float(np.linalg.norm(p.velocity(np.linspace(0, p.duration_s, 400)),
                                                              axis=1).mean())} for p in paths],
            "runs": {}}
        for plant in plants:
            picture = []
            for ctrl in controllers:
                spec = CONTROLLER_SPECS[ctrl]
                t0 = time.perf_counter()
                holds = []
                for i, target in enumerate(targets):
                    previous = (i - 1) % len(targets)  # the other target this one is reached from
                    for start, label in ((None, "straight"), (targets[previous].tip_m, f"target {previous}")):
                        r = hold_run(robot, spec, plant, start, target.tip_m)
                        r.update(target=i, kind=target.kind, start=label,
                                 move_reachable=reachable_moves[(i, "straight" if start is None else "target")])
                        holds.append(r)
                        picture.append({"controller": ctrl, "plant": plant, "target_m": target.tip_m.tolist(),
                                        "arm_length_m": robot.total_length_m, **r})
                        progress(f"  {arm} {plant} {ctrl}: target {i} ({target.kind}) from {label}: final "
                                 f"{mm(r['final_error_m'])} mm{'' if r['tracked'] else ' ' + ','.join(r['problems'])}")
                path_results = []
                for traj in paths:
                    r = path_run(robot, spec, plant, traj)
                    r.update(path=traj.name)
                    path_results.append(r)
                    progress(f"  {arm} {plant} {ctrl}: {traj.name}: RMSE {mm(r['rmse_m'])} mm"
                             f"{'' if r['tracked'] else ' ' + ','.join(r['problems'])}")
                    path_rows.append((arm, plant, ctrl, traj.name, r))
                s = summarize(holds, path_results)
                s.update(wall_s=time.perf_counter() - t0, peak_mib=peak_mib())
                arm_rec["runs"].setdefault(plant, {})[ctrl] = {"summary": s, "holds": holds, "paths": path_results}
                rows.append((arm, plant, ctrl, s))
            plot_workspace(picture, out / f"workspace_{arm}_{plant}.png",
                           title=f"{arm} arm, {plant} plant: final error after a 3 s move and a 4 s hold "
                                 f"({n_targets} targets, each from the straight arm and from another target)")
        (out / "results.json").write_text(json.dumps(record, indent=1))

    print(f"{'arm':<8} {'plant':<5} {'controller':<17} {'held':>11} {'final med':>10} {'final max':>10} "
          f"{'settle med':>10} {'unstable':>9} {'miss/unr':>8} {'path RMSE med':>13} {'path max':>9} "
          f"{'tensions [N]':>13} {'wall':>7} {'peak':>8}")
    for arm, plant, ctrl, s in rows:
        held = f"{s['held']}/{s['hold_runs']} {100 * s['held'] / max(s['hold_runs'], 1):.0f}%"
        settle = "inf" if not np.isfinite(s["settling_median_s"]) else f"{s['settling_median_s']:.2f}s"
        unstable = f"{s['untracked_holds']}+{s['untracked_paths']}"
        print(f"{arm:<8} {plant:<5} {ctrl:<17} {held:>11} {mm(s['final_median_m']):>8}mm {mm(s['final_max_m']):>8}mm "
              f"{settle:>10} {unstable:>9} {s['missed_on_unreachable_moves']:>8} "
              f"{mm(s['path_rmse_median_m']):>11}mm {mm(s['path_rmse_max_m']):>7}mm "
              f"{s['tension_min_n']:>5.1f}-{s['tension_max_n']:<7.1f} {s['wall_s']:>6.0f}s {s['peak_mib']:>5.0f}MiB")
    print(f"(held: final error <= {HELD_TOL_M * 1e3:g} mm, over 2 runs per target; unstable: hold runs + paths "
          "that did not track: diverged, saturated or pre-roll timed out; miss/unr: targets missed whose straight "
          "move leaves the workspace under the working limit)")
    if path_rows:
        print()
        names = list(dict.fromkeys(name for _, _, _, name, _ in path_rows))
        combos = list(dict.fromkeys((a, p, c) for a, p, c, _, _ in path_rows))
        print("path RMSE [mm] (! = did not track)")
        for arm in arms:
            arm_combos = [(p, c) for a, p, c in combos if a == arm]
            if not arm_combos:
                continue
            print(f"{arm:<24} " + " ".join(f"{p + ' ' + c:>22}" for p, c in arm_combos))
            for name in names:
                cells = []
                for p, c in arm_combos:
                    hit = [r for a, pp, cc, nn, r in path_rows if (a, pp, cc, nn) == (arm, p, c, name)]
                    cells.append(f"{(mm(hit[0]['rmse_m']) + ('' if hit[0]['tracked'] else '!')) if hit else '-':>22}")
                print(f"  {name:<22} " + " ".join(cells))
    print(f"pictures and results.json in {out}")


if __name__ == "__main__":
    raise SystemExit(main())
