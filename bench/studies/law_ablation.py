"""What the compliance law's reference governor and null-space leak each do: the fixed
compliance baseline with each of them on and off, on draws of the workspace benchmark's
recipes that are not the benchmark's own (its targets and paths are seed 0; held-out ones
are elsewhere), per arm and plant.

    OMP_NUM_THREADS=1 .venv/bin/python -m bench.studies.law_ablation          # both arms and plants
    OMP_NUM_THREADS=1 .venv/bin/python -m bench.studies.law_ablation --arms default --plants pcc --path-seeds 5

Holds: 16 targets of the training stream (``benchmark_targets`` with
``default_rng([TRAINING_SEED_OFFSET, 99])``), each reached from the straight arm and from the
previous target (32 runs), with the governor (``error_limit_m``) off and on. Paths: the
benchmark's 12 path slots drawn with ``--path-seeds`` (default 5, 6, 7), with the leak
(``null_leak_s``) off and on. Prints runs held / tracked, path RMSE and peak tension, and
draws the largest tension over time of the first loop around the axis (an ellipse or a
helix, not a Lissajous figure) that reaches the working limit without the leak
(``--plot``). The first target is reached from the last one, as in the benchmark. Variants: ``law`` = the baselines' law (control.baselines.COMPLIANCE_LAW),
``no governor`` / ``no leak`` = the same with that part off.
"""

from pathlib import Path

import numpy as np

from bench.common import QUICK_SLOTS, Bench, parser
from tdcr_twin.control.baselines import COMPLIANCE_LAW, compliance_params, make_controller
from tdcr_twin.control.mtj import MTJController
from tdcr_twin.robot import preset
from tdcr_twin.tasks.benchmark import (BENCHMARK_PATH_SLOTS, TRAINING_SEED_OFFSET, ControllerSpec, benchmark_paths,
                                       benchmark_targets, hold_run)
from tdcr_twin.tasks.evaluation import track
from tdcr_twin.tasks.plants import PCCPlant, TwinPlant


def spec(name: str, **params) -> ControllerSpec:
    return ControllerSpec(name, lambda robot, plant: make_controller("fixed", robot.name, plant)[0],
                          lambda robot, plant: compliance_params(**params))


VARIANTS = {"law": {}, "no governor": {"error_limit_m": None}, "no leak": {"null_leak_s": 0.0}}


def holds(robot, plant: str, variant: str, n_targets: int) -> str:
    """'held/runs' over the training-stream targets, each from the straight arm and the previous one."""
    targets = benchmark_targets(robot, np.random.default_rng([TRAINING_SEED_OFFSET, 99]), n_targets)
    s = spec(variant, **VARIANTS[variant])
    held = [hold_run(robot, s, plant, start, t.tip_m)["held"]
            for i, t in enumerate(targets) for start in (None, targets[i - 1].tip_m)]
    return f"{sum(held)}/{len(held)}"


def path_runs(robot, plant: str, variant: str, seeds, slots=BENCHMARK_PATH_SLOTS) -> list:
    """The paths of the benchmark's recipe (``slots``) drawn with each of ``seeds``."""
    s = spec(variant, **VARIANTS[variant])
    params = s.params_for(robot, plant)
    rows = []
    for seed in seeds:
        for traj in benchmark_paths(robot, np.random.default_rng(seed), slots=slots):
            p = PCCPlant(robot, dt_s=params.dt_s) if plant == "pcc" else TwinPlant(robot, dt_s=params.dt_s)
            res = track(MTJController(robot, params), s.tuner_factory(robot, plant), p, traj)
            m = res.metrics
            rows.append({"name": f"s{seed} {traj.name}", "traj": traj, "rmse_m": m["rmse_m"]["norm"],
                         "tracked": m["tracked"], "peak_n": float(m["tension_max_n"]),
                         "time_s": res.time_s, "tmax_n": res.tensions_n.max(axis=1)})
    return rows


def plot(rows_by_variant: dict, robot, plant: str, out: Path) -> str | None:

    from tdcr_twin.plots import subplots

    off, on = rows_by_variant["no leak"], rows_by_variant["law"]
    k = next((i for i, r in enumerate(off) if r["peak_n"] >= robot.tendons.working_limit_n - 1e-6
              and "lissajous" not in r["name"]), None)
    if k is None:
        return None
    fig, ax = subplots(figsize=(7, 3.2))
    with_leak = f"with it (null_leak_s = {COMPLIANCE_LAW['null_leak_s']} s)"
    for r, label in ((off[k], "without the null-space leak"), (on[k], with_leak)):
        ax.plot(r["time_s"], r["tmax_n"], label=f"{label}: RMSE {r['rmse_m'] * 1e3:.1f} mm"
                + ("" if r["tracked"] else ", did not track"))
    ax.axhline(robot.tendons.working_limit_n, color="k", lw=0.8, ls="--", label="working limit")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("largest tension [N]")
    ax.set_title(f"{robot.name} arm, {plant} plant, {off[k]['name']}", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    return off[k]["name"]


def main(argv=None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--arms", default="default,long")
    ap.add_argument("--plants", default="pcc,twin")
    ap.add_argument("--targets", type=int, default=16, help="training-stream targets for the hold runs")
    ap.add_argument("--path-seeds", default="5,6,7", help="seeds of the path draws (the benchmark's is 0)")
    ap.add_argument("--plot", metavar="DIR", help="write null_space_windup_ARM_PLANT.png here")
    ap.add_argument("--quick", action="store_true", help="two fast path slots per seed (a smoke test)")
    args = ap.parse_args(argv)
    try:
        seeds = [int(s) for s in args.path_seeds.split(",")]
    except ValueError:
        ap.error(f"--path-seeds must be comma-separated integers, got {args.path_seeds!r}")
    with Bench("law_ablation", args):
        ablate(args, seeds, QUICK_SLOTS if args.quick else BENCHMARK_PATH_SLOTS)
    return 0


def ablate(args, seeds, slots) -> None:
    """The table (see the module docstring), and the plots with ``--plot``."""
    print(f"{'arm':<8} {'plant':<5} {'variant':<12} {'held':>7} {'paths tracked':>14} {'path RMSE med/max':>19} "
          f"{'peak T med/max':>15}")
    for arm in args.arms.split(","):
        robot = preset(arm)
        for plant in args.plants.split(","):
            rows_by_variant = {}
            for variant in VARIANTS:
                held_s = holds(robot, plant, variant, args.targets) if variant != "no leak" else "-"
                rows = path_runs(robot, plant, variant, seeds, slots) if variant != "no governor" else []
                rows_by_variant[variant] = rows
                if rows:
                    rm = np.array([r["rmse_m"] for r in rows]) * 1e3
                    pk = np.array([r["peak_n"] for r in rows])
                    tr = f"{sum(r['tracked'] for r in rows)}/{len(rows)}"
                    rms = f"{np.median(rm):.1f} / {rm.max():.1f} mm"
                    pks = f"{np.median(pk):.0f} / {pk.max():.0f} N"
                else:
                    tr = rms = pks = "-"
                print(f"{arm:<8} {plant:<5} {variant:<12} {held_s:>7} {tr:>14} {rms:>19} {pks:>15}", flush=True)
            if args.plot:
                Path(args.plot).mkdir(parents=True, exist_ok=True)
                name = plot(rows_by_variant, robot, plant, Path(args.plot) / f"null_space_windup_{arm}_{plant}.png")
                if name:
                    print(f"  plotted {name} into {args.plot}", flush=True)
    print("(held: final error <= 2 mm; '-': that variant is not run on that part)")


if __name__ == "__main__":
    raise SystemExit(main())
