"""Transfer table: DRL-MTJ, Fuzzy-MTJ and fixed gains along eq. 15 (on `default`) and eq. 17
(on `long`), on the PCC plant, the nominal twin and 20 seeded twins whose tendon friction and
joint damping are drawn outside the training ranges. Fixed and fuzzy with the compliance law
(the PCC column with the PCC plant's baselines, the twin columns with the twin's) and with
the paper's law (``-paper``, its baselines); DRL-MTJ with the actor shipped for each
column's plant (``control.baselines.shipped_policy``: the PCC column takes
``drl_mtj_ROBOT_pcc.npz`` where there is one, the twin columns the arm's twin actor), each
with the law its file names (the ``drl`` row's ``law`` column says which, PCC / twin).
``--policy-default`` / ``--policy-long`` run one file on every column instead.

    .venv/bin/python bench/transfer.py [--twins 20] [--policy-default FILE] [--policy-long FILE]

Training ranges (configs/randomization.toml): damping scale 0.5-2, tendon friction 0-2 N.
Held out: damping scale in 0.25-0.5 or 2-4 (either side, equally likely), friction 2-4 N;
stiffness and disk mass nominal. Mean and worst RMSE of the tip-error norm (eq. 16) over the
held-out twins, and in how many of them DRL-MTJ beats Fuzzy-MTJ.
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

from tdcr_twin.control import MTJController  # noqa: E402
from tdcr_twin.control.baselines import make_controller  # noqa: E402
from tdcr_twin.evaluation import held_out_draws, track  # noqa: E402
from tdcr_twin.plants import PCCPlant, TwinPlant  # noqa: E402
from tdcr_twin.robot import preset  # noqa: E402
from tdcr_twin.trajectories import eq15, eq17  # noqa: E402
from tdcr_twin.twin import Twin  # noqa: E402


def rmse(robot, controller, plant, traj) -> float:
    """``controller``: (tuner, MTJParams)."""
    tuner, params = controller
    try:
        m = track(MTJController(robot, params), tuner, plant, traj).metrics
    except Exception as exc:  # a failed run counts, with its reason
        print(f"  run failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return float("inf")
    return m["rmse_m"]["norm"] * 1e3


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--twins", type=int, default=20)
    ap.add_argument("--policy-default", help="one actor file for every column on `default` (default: per plant)")
    ap.add_argument("--policy-long", help="one actor file for every column on `long` (default: per plant)")
    args = ap.parse_args()
    for policy in (args.policy_default, args.policy_long):
        if policy is not None and not Path(policy).exists():
            ap.error(f"no actor file {policy}")
    t_start = time.perf_counter()
    print(f"{'path':<5} {'robot':<8} {'controller':<12} {'PCC':>8} {'twin':>8} {'held-out mean':>14} "
          f"{'held-out worst':>15} {'DRL < fuzzy':>12}  {'law (PCC / twin)'}")
    for traj, rname, policy in ((eq15(), "default", args.policy_default), (eq17(), "long", args.policy_long)):
        robot = preset(rname)
        names = ["fixed", "fuzzy", "fixed-paper", "fuzzy-paper", "drl"]
        twin = Twin(robot)
        draws = held_out_draws(robot.n_tendons, args.twins)
        results = {}
        for name in names:
            base, _, law = name.partition("-")
            # one controller per plant: every run starts with the tuner's reset (evaluation.track)
            on_pcc, on_twin = (make_controller(base, rname, plant, law=law or None,
                                               policy=policy if name == "drl" else None) for plant in ("pcc", "twin"))
            laws = f"{on_pcc[1].law} / {on_twin[1].law}"
            pcc = rmse(robot, on_pcc, PCCPlant(robot), traj)
            twin.nominal()
            nominal = rmse(robot, on_twin, TwinPlant(twin), traj)
            held = []
            for d in draws:
                twin.set_parameters(**d)
                held.append(rmse(robot, on_twin, TwinPlant(twin), traj))
            twin.nominal()
            results[name] = (pcc, nominal, np.array(held), laws)
        for name in names:
            pcc, nominal, held, laws = results[name]
            wins = ""
            if name == "drl":
                wins = f"{int(np.sum(held < results['fuzzy'][2]))} of {len(held)}"
            print(f"{traj.name:<5} {rname:<8} {name:<12} {pcc:>6.1f}mm {nominal:>6.1f}mm {held.mean():>12.1f}mm "
                  f"{held.max():>13.1f}mm {wins:>12}  {laws}")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"wall time {time.perf_counter() - t_start:.1f} s, peak memory {peak:.0f} MiB")


if __name__ == "__main__":
    main()
