"""How low can eq. 15 go with fixed gains tuned *on eq. 15 itself*, and do such gains survive
anywhere else? An upper bound on what a gain schedule must beat, not a controller.

    OMP_NUM_THREADS=1 .venv/bin/python -m bench.studies.gain_oracle [--evals 300] [--law paper] [--plants pcc,twin]

For each plant (PCC, nominal twin) Nelder-Mead on the logarithms of six gains (x and y
shared, K_D + 0.01), started from the tuned fixed baseline, minimizes the eq. 15 RMSE on that
plant. Each optimum is then run on the other plant and along two seeded training paths
(``random_moves``, 8 moves). Cheating by construction: it sees the test path.

``--law compliance``: the same for the compliance law, started from each plant's tuned
baseline (tdcr_twin/control/compliance_baselines.json), K_D + 0.01 s: whether fixed gains of
that law can reach a figure at all (a bound on the baseline search, not a result).
``--moves N``: moves of the two training paths (8); a smoke test: ``--evals 2 --plants pcc --moves 2``.
"""

import numpy as np
from scipy.optimize import minimize

from bench.common import Bench, parser
from tdcr_twin.control import FixedGains, Gains, MTJController
from tdcr_twin.control.baselines import BASELINES, baseline_params, compliance_gains, compliance_params
from tdcr_twin.robot import load
from tdcr_twin.tasks.evaluation import track
from tdcr_twin.tasks.plants import PCCPlant, TwinPlant
from tdcr_twin.tasks.trajectories import eq15, random_moves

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
    ap = parser(__doc__)
    ap.add_argument("--evals", type=int, default=300, help="Nelder-Mead evaluations per plant")
    ap.add_argument("--law", choices=("paper", "compliance"), default="paper")
    ap.add_argument("--plants", default="pcc,twin", help="plants to search on (comma-separated)")
    ap.add_argument("--moves", type=int, default=8, help="moves of each of the two training paths")
    args = ap.parse_args(argv)
    with Bench("gain_oracle", args):
        search(args)
    return 0


def search(args) -> None:
    """The searches and the table (see the module docstring)."""
    robot = load("default")
    params = compliance_params() if args.law == "compliance" else baseline_params()

    def start(plant_name):
        f = (compliance_gains("default", plant_name).as_vector() if args.law == "compliance"
             else np.asarray(BASELINES["default"]["fixed"]))
        return np.log([f[0], f[2], f[3], f[5], f[6] + 0.01, f[8] + 0.01])

    plants = args.plants.split(",")
    theta0 = start(plants[-1])
    paths = {"eq15": eq15(), "moves s0": random_moves(robot, np.random.default_rng(0), args.moves),
             "moves s1": random_moves(robot, np.random.default_rng(1), args.moves)}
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
    print()


if __name__ == "__main__":
    raise SystemExit(main())
