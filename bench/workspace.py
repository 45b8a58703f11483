"""Workspace check of a robot: the largest tendon tension the paper's two reference paths
need on the PCC statics model (upright, under the robot's gravity).

    .venv/bin/python bench/workspace.py [--robot default] [--points 25]
"""

import argparse
import resource
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from tdcr_twin.robot import load  # noqa: E402
from tdcr_twin.statics import PCCStatics  # noqa: E402
from tdcr_twin.trajectories import eq15_path, eq17_circle  # noqa: E402
from tdcr_twin.workspace import reach  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--robot", default="default", help="preset name or TOML file")
    ap.add_argument("--points", type=int, default=25, help="samples of eq. 15 over t in [0, 2 pi]")
    args = ap.parse_args()
    t_start = time.perf_counter()
    robot = load(args.robot)
    solver = PCCStatics(robot)
    budget = robot.tendons.load_cell_range_n / 2
    print(f"robot {robot.name}: tension budget {budget:.0f} N (half the load-cell range)")
    print(f"{'path':<6} {'points':>6} {'unreachable':>11} {'max tension [N]':>16} {'at t [s]':>9} {'tip':>24}")
    for name, t in (("eq15", np.linspace(0, 2 * np.pi, args.points)), ("eq17", np.linspace(0, 20 * np.pi, 7))):
        pts = eq15_path(t) if name == "eq15" else eq17_circle(t)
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
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"wall time {time.perf_counter() - t_start:.1f} s, peak memory {peak:.0f} MiB")


if __name__ == "__main__":
    main()
