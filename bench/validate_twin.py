"""Twin against the PCC statics model: the full table, the convergence study and a plot.

    .venv/bin/python bench/validate_twin.py [--sets 200] [--plot docs/twin_vs_pcc.png]

For both presets, gravity off and on, seeded tension sets (tdcr_twin.validation: bends of
each segment up to 90 deg, distal tendons alone, single tendons) are settled on the twin
and solved with the three PCC variants of tdcr_twin.statics: "start" (Rao et al.'s CCsub,
the paper's plant), "simpson" (the moment averaged over each subsegment) and "mid" (at
its midpoint). Tip and whole-shape (every disk) errors in % of the backbone length.
Targets of the issue: tip RMS <= 1.5 %, max <= 4 %.
"""

import argparse
import os
import resource
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from tdcr_twin.model import ModelOptions  # noqa: E402
from tdcr_twin.robot import preset  # noqa: E402
from tdcr_twin.twin import Twin  # noqa: E402
from tdcr_twin.validation import compare_twin_pcc, random_tension_sets  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sets", type=int, default=200)
    ap.add_argument("--study-sets", type=int, default=40, help="sets per point of the convergence study")
    ap.add_argument("--plot", default=str(Path(__file__).resolve().parents[1] / "docs" / "twin_vs_pcc.png"))
    args = ap.parse_args()
    t_start = time.perf_counter()
    opts = ModelOptions()
    results = {}
    print(f"Twin ({opts.links_per_subsegment} links per subsegment, dt {opts.timestep_s} s) vs PCC, "
          f"{args.sets} seeded tension sets per row; errors in % of the backbone length")
    print(f"{'robot':<8} {'gravity':<7} {'PCC variant':<11} {'tip RMS':>8} {'tip max':>8} "
          f"{'disks RMS':>9} {'disks max':>9} {'unsettled':>9}")
    for name in ("default", "rao2021"):
        for grav in (False, True):
            robot = preset(name).with_gravity((0, 0, -9.81) if grav else (0, 0, 0))
            sets = random_tension_sets(robot, np.random.default_rng(2024), args.sets)
            twin = Twin(robot, opts)
            for mp in ("start", "simpson", "mid"):
                c = compare_twin_pcc(twin, robot, sets, moment_point=mp)
                s = c.summary(robot.total_length_m)
                results[(name, grav, mp)] = c
                print(f"{name:<8} {'on' if grav else 'off':<7} {mp:<11} {s['tip_rms_pct']:>7.2f}% {s['tip_max_pct']:>7.2f}% "
                      f"{s['disk_rms_pct']:>8.2f}% {s['disk_max_pct']:>8.2f}% {s['unsettled']:>9d}")
    print()
    print("Where they part, by kind of tension set (tip max %, gravity on, Simpson PCC):")
    for name in ("default", "rao2021"):
        c = results[(name, True, "simpson")]
        L = preset(name).total_length_m
        kinds = {}
        for s, e in zip(c.sets, c.tip_error_m):
            kinds.setdefault(s.kind, []).append(e / L * 100)
        print(f"  {name:<8} " + "  ".join(f"{k}: {max(v):.2f}% (n={len(v)})" for k, v in kinds.items()))
    print()
    print(f"Convergence study: links per subsegment ({args.study_sets} sets, gravity on); tip RMS / max in %")
    print(f"{'robot':<8} {'links':>5} {'vs PCC start':>16} {'vs PCC simpson':>16} {'vs PCC mid':>16} {'step [us]':>10}")
    for name in ("default", "rao2021"):
        robot = preset(name).with_gravity((0, 0, -9.81))
        sets = random_tension_sets(robot, np.random.default_rng(7), args.study_sets)
        for m in (1, 2, 3, 4, 6):
            twin = Twin(robot, ModelOptions(links_per_subsegment=m))
            t0 = time.perf_counter()
            twin.step(200)
            step_us = (time.perf_counter() - t0) / 200 * 1e6
            row = []
            for mp in ("start", "simpson", "mid"):
                s = compare_twin_pcc(twin, robot, sets, moment_point=mp).summary(robot.total_length_m)
                row.append(f"{s['tip_rms_pct']:.2f} / {s['tip_max_pct']:.2f}")
            mark = "  <- the twin's choice" if m == opts.links_per_subsegment else ""
            print(f"{name:<8} {m:>5d} {row[0]:>16} {row[1]:>16} {row[2]:>16} {step_us:>10.0f}{mark}")
    plot(results, args.plot)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\nplot: {args.plot}\nwall time {time.perf_counter() - t_start:.1f} s, peak memory {peak:.0f} MiB")


def plot(results, path):

    from tdcr_twin.plots import subplots

    fig, axes = subplots(1, 2, figsize=(12, 4.6), constrained_layout=True, sharey=True)
    markers = {"bend": "o", "distal": "s", "single": "^"}
    for ax, name in zip(axes, ("default", "rao2021")):
        L = preset(name).total_length_m
        for (n, grav, mp), c in results.items():
            if n != name:
                continue
            if mp == "mid":
                continue
            color = {("start", False): "tab:orange", ("start", True): "tab:red",
                     ("simpson", False): "tab:cyan", ("simpson", True): "tab:blue"}[(mp, grav)]
            for kind, mk in markers.items():
                sel = np.array([s.kind == kind for s in c.sets])
                ax.scatter(c.deflection_m[sel] / L * 100, c.tip_error_m[sel] / L * 100, s=10, marker=mk,
                           color=color, alpha=0.6,
                           label=f"PCC {mp}, gravity {'on' if grav else 'off'}" if kind == "bend" else None)
        ax.axhline(4.0, color="k", ls="--", lw=0.8)
        ax.axhline(1.5, color="k", ls=":", lw=0.8)
        ax.set_title(f"{name}: twin vs PCC (o bend, s distal alone, ^ single tendon)")
        ax.set_xlabel("PCC tip deflection from straight [% of length]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("tip distance twin - PCC [% of length]")
    axes[0].legend(fontsize=8)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
