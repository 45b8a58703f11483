"""Transfer table: DRL-MTJ, Fuzzy-MTJ and fixed gains along eq. 15 (on `default`) and eq. 17
(on `long`), on the PCC plant, the nominal twin and 20 seeded twins whose tendon friction and
joint damping are drawn outside the training ranges. Fixed and fuzzy with the compliance law
(the PCC column with the PCC plant's baselines, the twin columns with the twin's) and with
the paper's law (``-paper``, its baselines); DRL-MTJ with the actor shipped for each
column's plant (``control.baselines.shipped_policy``: the PCC column takes
``drl_mtj_ROBOT_pcc.npz`` where there is one, the twin columns the arm's twin actor), each
with the law its file names (the ``drl`` row's ``law`` column says which, PCC / twin).
``--policy-default`` / ``--policy-long`` run one file on every column instead. The
online-Jacobian peer needs no model and has one entry per arm, tuned on the twin: it runs that
entry on every column (its law column says "twin entry"), so its PCC column is the twin-tuned
peer on the PCC plant.

    OMP_NUM_THREADS=1 .venv/bin/python -m bench.studies.transfer [--twins 20] [--policy-default FILE]
        [--policy-long FILE] [--arms default,long] [--save]

Training ranges (configs/randomization.toml): damping scale 0.5-2, tendon friction 0-2 N.
Held out: damping scale in 0.25-0.5 or 2-4 (either side, equally likely), friction 2-4 N;
stiffness and disk mass nominal. Mean and worst RMSE of the tip-error norm (eq. 16) over the
held-out twins, and in how many of them DRL-MTJ beats Fuzzy-MTJ. ``--save`` keeps the table
(bench/results/transfer.txt, the README's block); a smoke test: ``--twins 1 --arms default``.
"""

import sys
from pathlib import Path

import numpy as np

from bench.common import Bench, comma_list, parser, split_controller
from tdcr_twin.control import build_controller
from tdcr_twin.control.baselines import make_controller
from tdcr_twin.robot import preset
from tdcr_twin.sim.model import ModelOptions
from tdcr_twin.sim.twin import Twin
from tdcr_twin.tasks.evaluation import held_out_draws, track
from tdcr_twin.tasks.plants import PCCPlant, TwinPlant
from tdcr_twin.tasks.trajectories import eq15, eq17

PATHS = {"default": eq15, "long": eq17}  # the path each arm is measured on
NAMES = ("fixed", "fuzzy", "fixed-paper", "fuzzy-paper", "drl", "online-jacobian")


def rmse(robot, controller, plant, traj) -> float:
    """``controller``: (tuner, MTJParams)."""
    tuner, params = controller
    try:
        m = track(build_controller(robot, params), tuner, plant, traj).metrics
    except Exception as exc:  # a failed run counts, with its reason
        print(f"  run failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return float("inf")
    return m["rmse_m"]["norm"] * 1e3


def main(argv=None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--twins", type=int, default=20)
    ap.add_argument("--policy-default", help="one actor file for every column on `default` (default: per plant)")
    ap.add_argument("--policy-long", help="one actor file for every column on `long` (default: per plant)")
    ap.add_argument("--arms", default="default,long", help="eq. 15 on `default`, eq. 17 on `long` (comma-separated)")
    args = ap.parse_args(argv)
    for policy in (args.policy_default, args.policy_long):
        if policy is not None and not Path(policy).exists():
            ap.error(f"no actor file {policy}")
    arms = comma_list(ap, args.arms, PATHS, "arm")
    policies = {"default": args.policy_default, "long": args.policy_long}
    with Bench("transfer", args) as bench, bench.table():
        print(f"{'path':<5} {'robot':<8} {'controller':<15} {'PCC':>8} {'twin':>8} {'held-out mean':>14} "
              f"{'held-out worst':>15} {'DRL < fuzzy':>12}  {'law (PCC / twin)'}")
        for rname in arms:
            traj, policy = PATHS[rname](), policies[rname]
            robot = preset(rname)
            twins = {}  # one twin per control period (its timestep divides it)
            draws = held_out_draws(robot.n_tendons, args.twins)
            results = {}
            for name in NAMES:
                base, law = split_controller(name)
                # one controller per plant: every run starts with the tuner's reset (evaluation.track)
                # (the peer has twin entries only: the twin's on both columns)
                on_pcc, on_twin = (make_controller(base, rname, "twin" if name == "online-jacobian" else plant,
                                                   law=law, policy=policy if name == "drl" else None)
                                   for plant in ("pcc", "twin"))
                laws = "twin entry" if name == "online-jacobian" else f"{on_pcc[1].law} / {on_twin[1].law}"
                pcc = rmse(robot, on_pcc, PCCPlant(robot, dt_s=on_pcc[1].dt_s), traj)
                dt = on_twin[1].dt_s
                twin = twins.setdefault(dt, Twin(robot, ModelOptions().for_period(dt)))
                twin.nominal()
                nominal = rmse(robot, on_twin, TwinPlant(twin, dt_s=dt), traj)
                held = []
                for d in draws:
                    twin.set_parameters(**d)
                    held.append(rmse(robot, on_twin, TwinPlant(twin, dt_s=dt), traj))
                results[name] = (pcc, nominal, np.array(held), laws)
            for name in NAMES:
                pcc, nominal, held, laws = results[name]
                wins = ""
                if name == "drl":
                    wins = f"{int(np.sum(held < results['fuzzy'][2]))} of {len(held)}"
                print(f"{traj.name:<5} {rname:<8} {name:<15} {pcc:>6.1f}mm {nominal:>6.1f}mm {held.mean():>12.1f}mm "
                      f"{held.max():>13.1f}mm {wins:>12}  {laws}")
        bench.footer()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
