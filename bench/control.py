"""Controller step time and the tracking table of the baselines.

    .venv/bin/python bench/control.py

Step time target: <= 50 us including the Jacobian (both laws). Tracking: the fixed gains and
Fuzzy-MTJ of tdcr_twin.control.baselines, with the compliance law (the plant's own baselines,
training/tune_compliance.py on the training path generator) and with the paper's law (its
baselines, training/tune_baselines.py on one-plane moves), on the PCC plant and the twin,
along eq. 15 (on the `default` arm) and eq. 17 (on
`long`: the circle is out of the default arm's reach), with the protocol of
tdcr_twin.evaluation (pre-roll up to 20 s, one period counted). Target: Fuzzy-MTJ on the PCC
plant along eq. 15 at or below the paper's 14.9 mm; every run stable, tensions within
[floor, working limit].
"""

import argparse
import os
import resource
import sys
import time
from pathlib import Path

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from tdcr_twin.control import Gains, MTJController, MTJParams  # noqa: E402
from tdcr_twin.control.baselines import compliance_params, make_controller  # noqa: E402
from tdcr_twin.evaluation import track  # noqa: E402
from tdcr_twin.kinematics import Kinematics  # noqa: E402
from tdcr_twin.plants import PCCPlant, TwinPlant  # noqa: E402
from tdcr_twin.robot import preset  # noqa: E402
from tdcr_twin.trajectories import eq15, eq17  # noqa: E402

FIXED = Gains([2, 2, 2], [20, 20, 20], [0, 0, 0])  # any gains: the step time does not depend on them


def main():
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                            epilog="no options: it runs the whole benchmark and prints its tables").parse_args()
    t_start = time.perf_counter()
    robot = preset("default")
    kin = Kinematics(robot)
    rng = np.random.default_rng(0)
    Ls = [kin.lengths_from_config(np.column_stack([[0.2, 0.2], rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)]))
          for _ in range(200)]
    steps = (("paper law, TJ", MTJParams(use_h=False)), ("paper law, MTJ", MTJParams(use_h=True)),
             ("compliance law without governor and leak", MTJParams(use_h=False, law="compliance")),
             ("compliance law as the baselines run it", compliance_params()))
    for label, params in steps:
        ctl = MTJController(robot, params)
        best = np.inf
        for _ in range(5):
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
        print(f"controller step ({label}, incl. Jacobian): "
              f"{(best - tip_cost) * 1e6:.1f} us "
              "(target <= 50 us)")
    print()
    print(f"{'path':<5} {'robot':<8} {'plant':<5} {'law':<10} {'gains':<6} {'RMSE x':>8} {'RMSE y':>8} {'RMSE z':>8} "
          f"{'RMSE':>8} {'max':>8} {'pre-roll':>9} {'tensions [N]':>14} {'wall':>6}")
    all_ok = True
    for traj, rname in ((eq15(), "default"), (eq17(), "long")):
        rob = preset(rname)
        for pname in ("pcc", "twin"):
            for law, gname in (("compliance", "fixed"), ("compliance", "fuzzy"),
                               ("paper", "fixed"), ("paper", "fuzzy")):
                plant = PCCPlant(rob) if pname == "pcc" else TwinPlant(rob)
                t0 = time.perf_counter()
                tuner, params = make_controller(gname, rname, pname, law=law)
                res = track(MTJController(rob, params), tuner, plant, traj)
                m = res.metrics
                all_ok &= m["tensions_within_limits"] and m["max_error_m"] < 0.1
                r = {k: v * 1e3 for k, v in m["rmse_m"].items()}
                pre = f"{m['preroll_s']:.1f} s" + ("" if m["preroll_converged"] else "!")
                print(f"{traj.name:<5} {rname:<8} {pname:<5} {law:<10} {gname:<6} {r['x']:>6.1f}mm {r['y']:>6.1f}mm "
                      f"{r['z']:>6.1f}mm {r['norm']:>6.1f}mm {m['max_error_m'] * 1e3:>6.1f}mm {pre:>9} "
                      f"{m['tension_min_n']:>5.1f}-{m['tension_max_n']:<7.1f} {time.perf_counter() - t0:>5.1f}s")
    print(f"every run within the tension limits and with max error < 100 mm: {'yes' if all_ok else 'NO'}")
    print("(! = the pre-roll timed out: the path's first point was not reached within 1 mm in 20 s)")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"wall time {time.perf_counter() - t_start:.1f} s, peak memory {peak:.0f} MiB")


if __name__ == "__main__":
    main()
