"""Twin against the PCC statics model: the full table, the convergence study and a plot.

    OMP_NUM_THREADS=1 .venv/bin/python -m bench.studies.validate_twin [--sets 200] [--study-sets 40]
        [--links 1,2,3,4,6] [--plot docs/twin_vs_pcc.png] [--save]

For both presets, gravity off and on, seeded tension sets (tdcr_twin.validation.pcc: bends of
each segment up to 90 deg, distal tendons alone, single tendons) are settled on the twin
and solved with the three PCC variants of tdcr_twin.pcc.statics: "start" (Rao et al.'s CCsub,
the paper's plant), "simpson" (the moment averaged over each subsegment) and "mid" (at
its midpoint). Tip and whole-shape (every disk) errors in % of the backbone length.
Targets of the issue: tip RMS <= 1.5 %, max <= 4 %. ``--save`` keeps the README's two tables
(bench/results/validate_twin.md and validate_twin_links.md).
"""

import time
from pathlib import Path

import numpy as np

from bench.common import Bench, parser
from tdcr_twin.pcc.sampling import random_tension_sets
from tdcr_twin.robot import preset
from tdcr_twin.sim.model import ModelOptions
from tdcr_twin.sim.twin import Twin
from tdcr_twin.validation.pcc import compare_twin_pcc

ROBOTS = ("default", "rao2021")
PLOT = Path(__file__).resolve().parents[2] / "docs" / "twin_vs_pcc.png"


def pct(s: dict, what: str) -> str:
    """``RMS / max %`` of ``what`` ("tip" or "disk") from a comparison's summary."""
    return f"{s[what + '_rms_pct']:.2f} / {s[what + '_max_pct']:.2f} %"


def readme_table(summaries: dict) -> str:
    """The README's main table: ``summaries[(robot, gravity, variant)]`` = compare_twin_pcc's summary."""
    lines = ["| robot | gravity | vs Simpson PCC: tip RMS / max | disks RMS / max | vs Rao's CCsub: tip RMS / max |",
             "|---|---|---|---|---|"]
    for name in ROBOTS:
        for grav in (False, True):
            simpson, start = summaries[(name, grav, "simpson")], summaries[(name, grav, "start")]
            lines.append(f"| {name} | {'on' if grav else 'off'} | {pct(simpson, 'tip')} | {pct(simpson, 'disk')} | "
                         f"{pct(start, 'tip')} |")
    return "\n".join(lines)


def readme_links_table(study: dict, step_us: dict) -> str:
    """The README's links table: ``study[(robot, links)]`` = the summary against the Simpson PCC,
    ``step_us[links]`` = the default arm's step time."""
    links = sorted(step_us)
    default = ModelOptions().links_per_subsegment
    heads = [f"{m} (default)" if m == default else str(m) for m in links]
    lines = ["| links per subsegment | " + " | ".join(heads) + " |",
             "|" + "---|" * (len(links) + 1)]
    for name in ROBOTS:
        lines.append(f"| {name} | " + " | ".join(pct(study[(name, m)], "tip") for m in links) + " |")
    lines.append("| step time (default arm) | " + " | ".join(f"{step_us[m]:.0f} us" for m in links) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--sets", type=int, default=200)
    ap.add_argument("--study-sets", type=int, default=40, help="sets per point of the convergence study")
    ap.add_argument("--links", default="1,2,3,4,6", help="links per subsegment in the convergence study")
    ap.add_argument("--plot", default=str(PLOT))
    args = ap.parse_args(argv)
    links = [int(m) for m in args.links.split(",")]
    with Bench("validate_twin", args) as bench:
        opts = ModelOptions()
        results, summaries = {}, {}
        print(f"Twin ({opts.links_per_subsegment} links per subsegment, dt {opts.timestep_s} s) vs PCC, "
              f"{args.sets} seeded tension sets per row; errors in % of the backbone length")
        print(f"{'robot':<8} {'gravity':<7} {'PCC variant':<11} {'tip RMS':>8} {'tip max':>8} "
              f"{'disks RMS':>9} {'disks max':>9} {'unsettled':>9}")
        for name in ROBOTS:
            for grav in (False, True):
                robot = preset(name).with_gravity((0, 0, -9.81) if grav else (0, 0, 0))
                sets = random_tension_sets(robot, np.random.default_rng(2024), args.sets)
                twin = Twin(robot, opts)
                for mp in ("start", "simpson", "mid"):
                    c = compare_twin_pcc(twin, robot, sets, moment_point=mp)
                    s = summaries[(name, grav, mp)] = c.summary(robot.total_length_m)
                    results[(name, grav, mp)] = c
                    print(f"{name:<8} {'on' if grav else 'off':<7} {mp:<11} {s['tip_rms_pct']:>7.2f}% "
                          f"{s['tip_max_pct']:>7.2f}% {s['disk_rms_pct']:>8.2f}% {s['disk_max_pct']:>8.2f}% "
                          f"{s['unsettled']:>9d}")
        print()
        print("Where they part, by kind of tension set (tip max %, gravity on, Simpson PCC):")
        for name in ROBOTS:
            c = results[(name, True, "simpson")]
            L = preset(name).total_length_m
            kinds = {}
            for s, e in zip(c.sets, c.tip_error_m):
                kinds.setdefault(s.kind, []).append(e / L * 100)
            print(f"  {name:<8} " + "  ".join(f"{k}: {max(v):.2f}% (n={len(v)})" for k, v in kinds.items()))
        print()
        print(f"Convergence study: links per subsegment ({args.study_sets} sets, gravity on); tip RMS / max in %")
        print(f"{'robot':<8} {'links':>5} {'vs PCC start':>16} {'vs PCC simpson':>16} {'vs PCC mid':>16} "
              f"{'step [us]':>10}")
        study, step_default = {}, {}
        for name in ROBOTS:
            robot = preset(name).with_gravity((0, 0, -9.81))
            sets = random_tension_sets(robot, np.random.default_rng(7), args.study_sets)
            for m in links:
                twin = Twin(robot, ModelOptions(links_per_subsegment=m))
                t0 = time.perf_counter()
                twin.step(200)
                step_us = (time.perf_counter() - t0) / 200 * 1e6
                if name == "default":
                    step_default[m] = step_us
                summary = {mp: compare_twin_pcc(twin, robot, sets, moment_point=mp).summary(robot.total_length_m)
                           for mp in ("start", "simpson", "mid")}
                study[(name, m)] = summary["simpson"]
                row = [f"{s['tip_rms_pct']:.2f} / {s['tip_max_pct']:.2f}" for s in summary.values()]
                mark = "  <- the twin's choice" if m == opts.links_per_subsegment else ""
                print(f"{name:<8} {m:>5d} {row[0]:>16} {row[1]:>16} {row[2]:>16} {step_us:>10.0f}{mark}")
        plot(results, args.plot)
        print(f"\nplot: {args.plot}")
        bench.keep(readme_table(summaries))
        bench.keep(readme_links_table(study, step_default), part="links")
    return 0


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
    raise SystemExit(main())
