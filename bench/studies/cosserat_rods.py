"""Twin against a Cosserat-rod reference: the 500 SoRoSim static shapes of a steel and a TPU
rod under gravity and two wrenches (../shared/data/opencr-ftdcr/sorosim_statics), built with
the twin's generator, with a study of the number of links.

    OMP_NUM_THREADS=1 .venv/bin/python -m bench.studies.cosserat_rods [--shapes 500] [--study-shapes 60] [--save]

Target (steel rod): mean tip error <= 0.3 % of the rod length, max <= 1 %. ``--save`` keeps
the README's table of the twin's own discretization (bench/results/cosserat_rods.md).
"""

import time
from pathlib import Path

from bench.common import Bench, parser
from tdcr_twin.validation.rods import SOROSIM_RODS, load_sorosim_statics, rod_tip_errors

DATA = Path(__file__).resolve().parents[3] / "shared" / "data" / "opencr-ftdcr" / "sorosim_statics"
LABELS = {"steel": "spring steel", "tpu": "TPU"}  # the README's names of the rods


def readme_table(errors_pct: dict) -> str:
    """The README's table: ``errors_pct[rod]`` = the tip errors [% of length] of the twin's own discretization."""
    lines = ["| rod | mean tip error | max tip error |", "|---|---|---|"]
    for which, e in errors_pct.items():
        lines.append(f"| {LABELS[which]}, {SOROSIM_RODS[which]['length_m']:g} m | {e.mean():.3f} % | {e.max():.3f} % |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--shapes", type=int, default=500)
    ap.add_argument("--study-shapes", type=int, default=60)
    ap.add_argument("--data", default=str(DATA))
    args = ap.parse_args(argv)
    with Bench("cosserat_rods", args) as bench:
        print(f"{'rod':<6} {'links':>5} {'torsion':>7} {'shapes':>6} {'mean tip err':>12} {'max tip err':>11} "
              f"{'time':>7}")
        # The twin's own discretization first (10 subsegments per half, 2 links each, no torsion),
        # then a study of links and torsion joints.
        rows = [("steel", 10, 2, False, args.shapes), ("tpu", 10, 2, False, args.shapes)]
        study = [("steel", 10, m, tors, args.study_shapes) for m in (1, 2, 4) for tors in (False, True)]
        own = {}
        for k, (which, nd, m, tors, n) in enumerate(rows + study):
            shapes = load_sorosim_statics(Path(args.data) / SOROSIM_RODS[which]["file"])[:n]
            t0 = time.perf_counter()
            e = rod_tip_errors(which, shapes, n_disks_per_half=nd, links_per_subsegment=m, torsion=tors)
            e = e / SOROSIM_RODS[which]["length_m"] * 100
            if k < len(rows):
                own[which] = e
            print(f"{which:<6} {2 * nd * m:>5d} {str(tors):>7} {len(e):>6d} {e.mean():>11.3f}% {e.max():>10.3f}% "
                  f"{time.perf_counter() - t0:>6.1f}s")
        bench.keep(readme_table(own))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
