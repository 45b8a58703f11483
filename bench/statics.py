"""Benchmark: PCC statics solve times (cold and warm), kinematics + Jacobian time, and the
accuracy of the PCC model against the closed-form arc. Prints tables; run on one core:

    make bench            (or: .venv/bin/python bench/statics.py)

Targets (issue 2): warm solve <= 2 ms, cold <= 20 ms, kinematics + Jacobian <= 20 us.
"""

import argparse
import os

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")  # one core, before numpy is imported

import resource  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from tdcr_twin.kinematics import Kinematics  # noqa: E402
from tdcr_twin.robot import preset  # noqa: E402
from tdcr_twin.statics import PCCStatics  # noqa: E402


def stats_ms(samples):
    a = np.asarray(samples) * 1e3
    return np.median(a), np.percentile(a, 95), a.max()


def bench_statics(name, rng):
    robot = preset(name)
    solver = PCCStatics(robot)
    wl = robot.tendons.working_limit_n
    # Cold: random tension sets within 40 % of the working limit, from the straight arm.
    cold, iters = [], []
    for _ in range(30):
        T = rng.uniform(0, 0.4 * wl, robot.n_tendons)
        t0 = time.perf_counter()
        res = solver.solve(T)
        cold.append(time.perf_counter() - t0)
        iters.append(res.iterations)
    # Warm: a 100 Hz control loop; tensions follow slow sinusoids (0.2-0.5 Hz, +-10 % of the
    # working limit around 15 %), each solve starts from the previous one.
    dt = 0.01
    freq = rng.uniform(0.2, 0.5, robot.n_tendons)
    phase = rng.uniform(0, 2 * np.pi, robot.n_tendons)
    warm, witers = [], []
    res = solver.solve(0.15 * wl + 0.1 * wl * np.sin(phase))
    for k in range(1, 500):
        T = 0.15 * wl + 0.1 * wl * np.sin(2 * np.pi * freq * k * dt + phase)
        t0 = time.perf_counter()
        res = solver.solve(T, warm_start=res)
        warm.append(time.perf_counter() - t0)
        witers.append(res.iterations)
    return cold, np.mean(iters), warm, np.mean(witers), res.residual_nm


def bench_kinematics(name, rng):
    robot = preset(name)
    kin = Kinematics(robot)
    Ls = [kin.lengths_from_config(np.column_stack([[s.length_m for s in robot.segments],
                                                    rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)]))
          for _ in range(200)]
    for L in Ls[:20]:
        kin.tip_and_jacobian(L)  # warm-up
    reps = 25
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(reps):
            for L in Ls:
                kin.tip_and_jacobian(L)
        best = min(best, (time.perf_counter() - t0) / (reps * len(Ls)))
    return best


def closed_form_deviation(name):
    """Tip distance between PCC and the closed-form arc kappa = T r / (E I), one proximal tendon."""
    robot = preset(name).with_gravity((0, 0, 0))
    solver = PCCStatics(robot)
    seg1, seg2 = robot.segments
    ei, r = robot.backbone.bending_stiffness_nm2, seg1.pitch_radius_m
    rows = []
    res = None
    for theta in (0.1, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0):
        T = np.zeros(robot.n_tendons)
        T[0] = theta / seg1.length_m * ei / r
        res = solver.solve(T, warm_start=res)
        kappa = T[0] * r / ei
        a = robot.tendon_angles_rad[0]
        d, z = np.array([np.cos(a), np.sin(a), 0]), np.array([0, 0, 1.0])
        tip = (1 - np.cos(theta)) / kappa * d + np.sin(theta) / kappa * z + seg2.length_m * (np.sin(theta) * d + np.cos(theta) * z)
        rows.append((theta, T[0], np.linalg.norm(res.tip_m - tip) * 1e3))
    return rows


def main():
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                            epilog="no options: it runs the whole benchmark and prints its tables").parse_args()
    t_start = time.perf_counter()
    rng = np.random.default_rng(0)
    print("PCC statics solve times (one core)")
    print(f"{'robot':<9} {'unknowns':>8} {'cold median':>12} {'cold p95':>9} {'cold iters':>10} "
          f"{'warm median':>12} {'warm p95':>9} {'warm iters':>10} {'residual':>9}")
    for name in ("default", "rao2021"):
        cold, ci, warm, wi, resid = bench_statics(name, rng)
        c, w = stats_ms(cold), stats_ms(warm)
        n = 2 * preset(name).n_disks
        print(f"{name:<9} {n:>8d} {c[0]:>9.2f} ms {c[1]:>6.2f} ms {ci:>10.1f} {w[0]:>9.2f} ms "
              f"{w[1]:>6.2f} ms {wi:>10.2f} {resid:>9.1e}")
    print("targets: warm <= 2 ms, cold <= 20 ms (the published C++ implementation: about 10 ms)")
    print()
    print("CC kinematics + closed-form Jacobian (tip (3,) and J (3, 6) from 6 tendon lengths)")
    for name in ("default", "rao2021"):
        print(f"{name:<9} {bench_kinematics(name, rng) * 1e6:8.1f} us per call   (target <= 20 us)")
    print()
    print("PCC vs closed-form arc, one proximal tendon, weightless arm (tip distance)")
    print(f"{'bend [rad]':>10} " + " ".join(f"{n + ' T [N]':>14} {n + ' [mm]':>14}" for n in ("default", "rao2021")))
    a, b = closed_form_deviation("default"), closed_form_deviation("rao2021")
    for (th, ta, da), (_, tb, db) in zip(a, b):
        print(f"{th:>10.2f} {ta:>14.2f} {da:>14.4f} {tb:>14.3f} {db:>14.4f}")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print()
    print(f"wall time {time.perf_counter() - t_start:.1f} s, peak memory {peak:.0f} MiB")


if __name__ == "__main__":
    main()
