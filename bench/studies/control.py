"""Controller step time and the tracking table of the baselines.

    OMP_NUM_THREADS=1 .venv/bin/python -m bench.studies.control [--quick] [--save]

Step time target: <= 50 us including the Jacobian (both laws). Tracking: the fixed gains and
Fuzzy-MTJ of tdcr_twin.control.baselines, with the compliance law (the plant's own baselines,
training/tune_compliance.py on the training path generator) and with the paper's law (its
baselines, training/tune_baselines.py on one-plane moves), on the PCC plant and the twin,
along eq. 15 (on the `default` arm) and eq. 17 (on
`long`: the circle is out of the default arm's reach), with the protocol of
tdcr_twin.tasks.evaluation (pre-roll up to 20 s, one period counted). Target: Fuzzy-MTJ on the PCC
plant along eq. 15 at or below the paper's 14.9 mm; every run stable, tensions within
[floor, working limit]. ``--save`` keeps the tracking table (bench/results/control.txt, the
README's block); ``--quick``: step times over 20 configurations, eq. 15 only (a smoke test).
"""

import time

import numpy as np

from bench.common import Bench, parser
from tdcr_twin.control import Gains, MTJController, MTJParams
from tdcr_twin.control.baselines import compliance_params, make_controller
from tdcr_twin.pcc.kinematics import Kinematics
from tdcr_twin.robot import preset
from tdcr_twin.tasks.evaluation import track
from tdcr_twin.tasks.plants import PCCPlant, TwinPlant
from tdcr_twin.tasks.trajectories import eq15, eq17

FIXED = Gains([2, 2, 2], [20, 20, 20], [0, 0, 0])  # any gains: the step time does not depend on them


def main(argv=None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--quick", action="store_true", help="step times over 20 configurations, eq. 15 only")
    args = ap.parse_args(argv)
    with Bench("control", args) as bench:
        robot = preset("default")
        kin = Kinematics(robot)
        rng = np.random.default_rng(0)
        Ls = [kin.lengths_from_config(np.column_stack([[0.2, 0.2], rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)]))
              for _ in range(20 if args.quick else 200)]
        steps = (("paper law, TJ", MTJParams(use_h=False)), ("paper law, MTJ", MTJParams(use_h=True)),
                 ("compliance law without governor and leak", MTJParams(use_h=False, law="compliance")),
                 ("compliance law as the baselines run it", compliance_params()))
        for label, params in steps:
            ctl = MTJController(robot, params)
            best = np.inf
            for _ in range(1 if args.quick else 5):
                t0 = time.perf_counter()
                for L in Ls:
                    tip = kin.tip(L)
                    ctl.step(tip, L, tip + 0.01, np.zeros(3), FIXED)
                best = min(best, (time.perf_counter() - t0) / len(Ls))
            # kin.tip is part of the loop above only to make a measurement; subtract it.
            t0 = time.perf_counter()
            for L in Ls:
                kin.tip(L)
            tip_cost = (time.perf_counter() - t0) / len(Ls)
            print(f"controller step ({label}, incl. Jacobian): {(best - tip_cost) * 1e6:.1f} us (target <= 50 us)")
        print()
        all_ok = True
        paths = ((eq15(), "default"),) if args.quick else ((eq15(), "default"), (eq17(), "long"))
        with bench.table():
            print(f"{'path':<5} {'robot':<8} {'plant':<5} {'law':<10} {'gains':<6} {'RMSE x':>8} {'RMSE y':>8} "
                  f"{'RMSE z':>8} {'RMSE':>8} {'max':>8} {'pre-roll':>9} {'tensions [N]':>14} {'wall':>6}")
            for traj, rname in paths:
                rob = preset(rname)
                for pname in ("pcc", "twin"):
                    for law, gname in (("compliance", "fixed"), ("compliance", "fuzzy"),
                                       ("paper", "fixed"), ("paper", "fuzzy")):
                        t0 = time.perf_counter()
                        tuner, params = make_controller(gname, rname, pname, law=law)
                        plant = (PCCPlant if pname == "pcc" else TwinPlant)(rob, dt_s=params.dt_s)
                        res = track(MTJController(rob, params), tuner, plant, traj)
                        m = res.metrics
                        all_ok &= m["tensions_within_limits"] and m["max_error_m"] < 0.1
                        r = {k: v * 1e3 for k, v in m["rmse_m"].items()}
                        pre = f"{m['preroll_s']:.1f} s" + ("" if m["preroll_converged"] else "!")
                        print(f"{traj.name:<5} {rname:<8} {pname:<5} {law:<10} {gname:<6} {r['x']:>6.1f}mm "
                              f"{r['y']:>6.1f}mm {r['z']:>6.1f}mm {r['norm']:>6.1f}mm {m['max_error_m'] * 1e3:>6.1f}mm "
                              f"{pre:>9} {m['tension_min_n']:>5.1f}-{m['tension_max_n']:<7.1f} "
                              f"{time.perf_counter() - t0:>5.1f}s")
        print(f"every run within the tension limits and with max error < 100 mm: {'yes' if all_ok else 'NO'}")
        print("(! = the pre-roll timed out: the tip had not settled within 1 mm of the path's first point in 20 s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
