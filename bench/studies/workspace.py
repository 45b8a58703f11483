"""Workspace check of a robot: the largest tendon tension the paper's two reference paths
need on the PCC statics model (upright, under the robot's gravity).

    OMP_NUM_THREADS=1 .venv/bin/python -m bench.studies.workspace [--robot default] [--points 25] [--circle-points 7]
"""

import numpy as np

from bench.common import Bench, parser
from tdcr_twin.pcc.inverse import reach
from tdcr_twin.pcc.statics import PCCStatics
from tdcr_twin.robot import load
from tdcr_twin.tasks.trajectories import load as load_path


def main(argv=None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--robot", default="default", help="preset name or TOML file")
    ap.add_argument("--points", type=int, default=25, help="samples of eq. 15 over t in [0, 2 pi]")
    ap.add_argument("--circle-points", type=int, default=7, help="samples of eq. 17 over t in [0, 20 pi]")
    args = ap.parse_args(argv)
    with Bench("workspace", args):
        robot = load(args.robot)
        solver = PCCStatics(robot)
        budget = robot.tendons.load_cell_range_n / 2
        print(f"robot {robot.name}: tension budget {budget:.0f} N (half the load-cell range)")
        print(f"{'path':<6} {'points':>6} {'unreachable':>11} {'max tension [N]':>16} {'at t [s]':>9} {'tip':>24}")
        for name, n in (("eq15", args.points), ("eq17", args.circle_points)):
            traj = load_path(name)
            t = np.linspace(0, traj.duration_s, n)
            pts = traj.position(t)
            worst, where, missing = 0.0, None, 0
            for ti, p in zip(t, pts):
                out = reach(solver, p, max_tension_n=budget, lowest=True)  # the lowest tensions, not the first found
                if out is None:
                    missing += 1
                    continue
                if out.tensions_n.max() > worst:
                    worst, where = out.tensions_n.max(), (ti, p)
            at = f"{where[0]:>9.2f} {np.array2string(where[1], precision=3):>24}" if where else f"{'-':>9} {'-':>24}"
            print(f"{name:<6} {len(t):>6d} {missing:>11d} {worst:>16.1f} {at}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
