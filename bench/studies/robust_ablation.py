"""Ablation of the compliance law's robustness parts on the robustness bench's plants: the
installed fixed baseline of each arm (eq. 15 on `default`, eq. 17 on `long`, the twin) with
one part switched off at a time, its gains and other parameters as installed (not retuned
without the part, so a row says what the part does for these gains, not what a law without
it could reach):

- no tip prediction (``predict_tip`` off: the law acts on the camera's tip as it arrives);
- no offset age (``tip_offset_age_s`` 0: the camera's correction used as soon as it comes);
- no tendon damping (``tendon_damping_n_s_m`` 0);
- no null-space leak (``null_leak_s`` 0) and no reference governor (``error_limit_m`` off),
  the two parts the workspace needed (``bench/studies/law_ablation.py``), for comparison;
- no tip lead (``tip_lead_s`` 0), on an arm whose baseline has one (`long`);
- no reference preview (``reference_preview_s`` 0) and the 50 ms period (``dt_s`` 0.05, no
  preview and no friction compensation or adaptation, which at 50 ms keeps the holds from settling: on
  `default`'s validation family 2 of 24 pre-rolls settled with 1 N, 19 of 24 without), on an
  arm whose baseline runs faster than 50 ms (both, at 10 ms);
- no friction compensation (``friction_compensation_n`` 0 and no adaptation), on an arm whose
  baseline has one (both);
- no friction adaptation (``friction_adaptation_n_m_s`` 0: the compensation fixed at its start
  value), on an arm whose baseline adapts it (both).

The conditions are the robustness bench's (``bench.studies.robustness.conditions``, its seed):
nominal, the 100 and 150 ms cameras, the USB camera, and the twins inside and outside the
training ranges (mean, worst, how many tracked); on `long` also the cascade rows.

    OMP_NUM_THREADS=1 .venv/bin/python -m bench.studies.robust_ablation [--twins 20] [--arms default,long]
        [--workers 2] [--save]
    OMP_NUM_THREADS=1 .venv/bin/python -m bench.studies.robust_ablation --quick   # 2 twins, `default`
"""

from __future__ import annotations

import os

from bench.common import Bench, comma_list, parser
from bench.studies.robustness import PATHS, RIG_ARM, cell, conditions, path_job, run_all, summary
from tdcr_twin.robot import preset
from tdcr_twin.control.baselines import make_controller

PARTS = {  # row name -> MTJParams overrides of the installed fixed baseline
    "installed": {},
    "no tip prediction": {"predict_tip": False, "tip_offset_age_s": 0.0, "tip_lead_s": 0.0},  # the lead needs it
    "no offset age": {"tip_offset_age_s": 0.0},
    "no tendon damping": {"tendon_damping_n_s_m": 0.0},
    "no null-space leak": {"null_leak_s": 0.0},
    "no reference governor": {"error_limit_m": None},
    "no tip lead": {"tip_lead_s": 0.0},
    "no reference preview": {"reference_preview_s": 0.0},
    "50 ms period": {"dt_s": 0.05, "reference_preview_s": 0.0, "friction_compensation_n": 0.0,
                     "friction_adaptation_n_m_s": 0.0},  # 50 ms: off
    "no friction compensation": {"friction_compensation_n": 0.0, "friction_adaptation_n_m_s": 0.0},
    "no friction adaptation": {"friction_adaptation_n_m_s": 0.0},
}
COLUMNS = ("nominal", "delay 100 ms", "delay 150 ms", "USB camera", "inside", "outside", "cascade",
           "cascade 1.5 N 0.6x")


def parts_for(arm: str) -> dict:
    """The rows of PARTS that change ``arm``'s installed fixed baseline (a part it does not use,
    such as a lead `default` runs without, is left out), "installed" first."""
    _, params = make_controller("fixed", arm, "twin")
    return {name: over for name, over in PARTS.items()
            if not over or any(getattr(params, k) != v for k, v in over.items())}


def table_markdown(results: dict) -> str:
    """Per arm and part: the RMSE [mm] per condition (mean / worst on the twins; runs that did
    not track in brackets)."""
    cols = [c for c in COLUMNS if any(c in rows for by_part in results.values() for rows in by_part.values())]
    lines = ["| path, arm | law | " + " | ".join(cols) + " |", "|---|---|" + "---|" * len(cols)]
    for arm, by_part in results.items():
        for part, rows in by_part.items():
            cells = [cell(rows.get(c), worst=c in ("inside", "outside")) for c in cols]
            lines.append(f"| {PATHS[arm]().name}, `{arm}` | {part} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--twins", type=int, default=20, help="twins inside and outside the training ranges (each)")
    ap.add_argument("--arms", default="default,long", help="comma-separated, of " + ", ".join(PATHS))
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="processes (default 2)")
    ap.add_argument("--quick", action="store_true", help="a smoke test: 2 twins, `default`")
    args = ap.parse_args(argv)
    if args.quick:
        args.twins, args.arms = 2, "default"
    arms = comma_list(ap, args.arms, PATHS, "arm")
    if args.twins < 1 or args.workers < 1:
        ap.error("--twins and --workers must be >= 1")
    results: dict = {}
    with Bench("robust_ablation", args) as bench:
        for arm in arms:
            conds = {c: vs for c, vs in conditions(preset(arm).n_tendons, args.twins, cascade=arm == RIG_ARM).items()
                     if c in COLUMNS}
            parts = parts_for(arm)
            jobs = [(arm, "fixed", v, over) for over in parts.values() for vs in conds.values() for v in vs]
            runs = iter(run_all(path_job, jobs, args.workers, f"{arm} ablation"))
            results[arm] = {part: {c: summary([next(runs) for _ in vs]) for c, vs in conds.items()} for part in parts}
        print(f"{'path':<5} {'robot':<8} {'law':<25} {'condition':<18} {'mean':>9} {'worst':>9} {'tracked':>8}")
        for arm in arms:
            for part, rows in results[arm].items():
                for c, s in rows.items():
                    print(f"{PATHS[arm]().name:<5} {arm:<8} {part:<25} {c:<18} {s['mean_mm']:>7.1f}mm "
                          f"{s['worst_mm']:>7.1f}mm {s['tracked']:>3}/{s['n']:<4}")
        bench.keep(table_markdown(results))  # the saved table: the markdown (the printout is not kept)
        bench.footer()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
