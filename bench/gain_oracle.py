"""How low can eq. 15 go with fixed gains tuned *on eq. 15 itself*, and do such gains survive
anywhere else? An upper bound on what a gain schedule must beat, not a controller.

    .venv/bin/python bench/gain_oracle.py [--evals 300]

For each plant (PCC, nominal twin) Nelder-Mead on the logarithms of six gains (x and y
shared, K_D + 0.01), started from the tuned fixed baseline, minimizes the eq. 15 RMSE on that
plant. Each optimum is then run on the other plant and along two seeded training paths
(``random_moves``, 8 moves). Cheating by construction: it sees the test path.

``--law compliance``: the same for the compliance law, started from each plant's tuned
baseline (tdcr_twin/control/compliance_baselines.json), K_D + 0.01 s: whether fixed gains of
that law can reach a figure at all (a bound on the baseline search, not a result).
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
from scipy.optimize import minimize  # noqa: E402

from tdcr_twin.control import FixedGains, Gains, MTJController  # noqa: E402
from tdcr_twin.control.baselines import BASELINES, baseline_params, compliance_gains, compliance_params  # noqa: E402
from tdcr_twin.evaluation import track  # noqa: E402
from tdcr_twin.plants import PCCPlant, TwinPlant  # noqa: E402
from tdcr_twin.robot import load  # noqa: E402
from tdcr_twin.trajectories import eq15, random_moves  # noqa: E402

FAIL_M = 10.0


def gains_of(theta) -> Gains:
    v = np.exp(theta)
    return Gains(np.array([v[0], v[0], v[1]]), np.array([v[2], v[2], v[3]]),
                 np.maximum(np.array([v[4], v[4], v[5]]) - 0.01, 0.0))


def rmse(robot, gains: Gains, plant_name: str, traj, params=None) -> tuple[float, float]:
    plant = PCCPlant(robot) if plant_name == "pcc" else TwinPlant(robot)
    try:
        m = track(MTJController(robot, params or baseline_params()), FixedGains(gains), plant, traj).metrics
    except Exception:
        return FAIL_M, float("nan")
    c = m["rmse_m"]["norm"]
    return (float(c), float(m["tension_max_n"])) if np.isfinite(c) else (FAIL_M, float("nan"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--evals", type=int, default=300, help="Nelder-Mead evaluations per plant")
    ap.add_argument("--law", choices=("paper", "compliance"), default="paper")
    ap.add_argument("--plants", default="pcc,twin", help="plants to search on (comma-separated)")
    args = ap.parse_args(argv)
    t0 = time.time()
    robot = load("default")
    params = compliance_params() if args.law == "compliance" else baseline_params()

    def start(plant_name):
        f = (compliance_gains("default", plant_name).as_vector() if args.law == "compliance"
             else np.asarray(BASELINES["default"]["fixed"]))
        return np.log([f[0], f[2], f[3], f[5], f[6] + 0.01, f[8] + 0.01])

    plants = args.plants.split(",")
    theta0 = start(plants[-1])
    paths = {"eq15": eq15(), "moves s0": random_moves(robot, np.random.default_rng(0), 8),
             "moves s1": random_moves(robot, np.random.default_rng(1), 8)}
    optima = {"baseline": theta0}
    for plant_name in plants:
        res = minimize(lambda th, p=plant_name: rmse(robot, gains_of(th), p, paths["eq15"], params)[0], start(plant_name),
                       method="Nelder-Mead", options={"maxfev": args.evals})
        optima[f"eq15-opt {plant_name}"] = res.x
        print(f"eq15-opt {plant_name}: {res.fun * 1e3:.1f} mm after {res.nfev} runs; "
              f"K_P x,z {np.exp(res.x[0]):.3g} {np.exp(res.x[1]):.3g}, K_I x,z {np.exp(res.x[2]):.3g} "
              f"{np.exp(res.x[3]):.3g}, K_D x,z {max(np.exp(res.x[4]) - 0.01, 0):.3g} "
              f"{max(np.exp(res.x[5]) - 0.01, 0):.3g}", flush=True)
    print()
    print(f"{'gains':<15} {'path':<9} {'PCC RMSE':>9} {'max T':>7} {'twin RMSE':>10} {'max T':>7}")
    for name, th in optima.items():
        for pname, traj in paths.items():
            (cp, tp), (ct, tt) = (rmse(robot, gains_of(th), "pcc", traj, params),
                                  rmse(robot, gains_of(th), "twin", traj, params))
            print(f"{name:<15} {pname:<9} {cp * 1e3:7.1f}mm {tp:6.1f}N {ct * 1e3:8.1f}mm {tt:6.1f}N")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\nwall {time.time() - t0:.0f} s, peak memory {peak:.0f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
