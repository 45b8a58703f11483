"""Benchmark: PCC statics solve times (cold and warm), kinematics + Jacobian time, and the
accuracy of the PCC model against the closed-form arc. Prints tables; run on one core:

    make bench            (or: OMP_NUM_THREADS=1 .venv/bin/python -m bench.timing.statics [--quick])

Targets (issue 2): warm solve <= 2 ms, cold <= 20 ms, kinematics + Jacobian <= 20 us.
``--save`` keeps the README's table (bench/results/statics.md); ``--quick``: a few samples
of each (a smoke test).
"""

import time

import numpy as np

from bench.common import Bench, parser
from tdcr_twin.pcc.kinematics import Kinematics
from tdcr_twin.pcc.statics import PCCStatics
from tdcr_twin.robot import preset

ROBOTS = ("default", "rao2021")


def stats_ms(samples):
    a = np.asarray(samples) * 1e3
    return np.median(a), np.percentile(a, 95), a.max()


def bench_statics(name, rng, n_cold=30, n_warm=500):
    robot = preset(name)
    solver = PCCStatics(robot)
    wl = robot.tendons.working_limit_n
    # Cold: random tension sets within 40 % of the working limit, from the straight arm.
    cold, iters = [], []
    for _ in range(n_cold):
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
    for k in range(1, n_warm):
        T = 0.15 * wl + 0.1 * wl * np.sin(2 * np.pi * freq * k * dt + phase)
        t0 = time.perf_counter()
        res = solver.solve(T, warm_start=res)
        warm.append(time.perf_counter() - t0)
        witers.append(res.iterations)
    return cold, np.mean(iters), warm, np.mean(witers), res.residual_nm


def bench_kinematics(name, rng, reps=25):
    robot = preset(name)
    kin = Kinematics(robot)
    Ls = [kin.lengths_from_config(np.column_stack([[s.length_m for s in robot.segments],
                                                    rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)]))
          for _ in range(200)]
    for L in Ls[:20]:
        kin.tip_and_jacobian(L)  # warm-up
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


def readme_table(rows: dict) -> str:
    """The README's table: ``rows[robot] = (cold (median, p95, max) [ms], warm (same), kinematics [s],
    residual [N m])`` for each of ROBOTS."""
    cells = {"PCC statics, cold solve from straight (median / p95)": ("{c[0]:.1f} / {c[1]:.1f} ms", "<= 20 ms"),
             "PCC statics, warm solve in a 100 Hz loop (median / p95)": ("{w[0]:.2f} / {w[1]:.2f} ms", "<= 2 ms"),
             "CC kinematics + closed-form Jacobian": ("{k:.1f} us", "<= 20 us"),
             "moment residual at convergence": ("{r:.0e} N m", "<= 1e-9 N m")}
    lines = [f"| quantity | {' | '.join(ROBOTS)} | target |", "|---|---|---|---|"]
    for quantity, (fmt, target) in cells.items():
        values = [fmt.format(c=c, w=w, k=k * 1e6, r=r) for c, w, k, r in (rows[n] for n in ROBOTS)]
        lines.append(f"| {quantity} | {' | '.join(values)} | {target} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--quick", action="store_true", help="a few samples of each (a smoke test)")
    args = ap.parse_args(argv)
    sizes = {"n_cold": 3, "n_warm": 20} if args.quick else {}
    reps = 1 if args.quick else 25
    with Bench("statics", args) as bench:
        rng = np.random.default_rng(0)
        rows = {}
        print("PCC statics solve times (one core)")
        print(f"{'robot':<9} {'unknowns':>8} {'cold median':>12} {'cold p95':>9} {'cold iters':>10} "
              f"{'warm median':>12} {'warm p95':>9} {'warm iters':>10} {'residual':>9}")
        for name in ROBOTS:
            cold, ci, warm, wi, resid = bench_statics(name, rng, **sizes)
            c, w = stats_ms(cold), stats_ms(warm)
            rows[name] = [c, w, None, resid]
            n = 2 * preset(name).n_disks
            print(f"{name:<9} {n:>8d} {c[0]:>9.2f} ms {c[1]:>6.2f} ms {ci:>10.1f} {w[0]:>9.2f} ms "
                  f"{w[1]:>6.2f} ms {wi:>10.2f} {resid:>9.1e}")
        print("targets: warm <= 2 ms, cold <= 20 ms (the published C++ implementation: about 10 ms)")
        print()
        print("CC kinematics + closed-form Jacobian (tip (3,) and J (3, 6) from 6 tendon lengths)")
        for name in ROBOTS:
            rows[name][2] = bench_kinematics(name, rng, reps)
            print(f"{name:<9} {rows[name][2] * 1e6:8.1f} us per call   (target <= 20 us)")
        print()
        print("PCC vs closed-form arc, one proximal tendon, weightless arm (tip distance)")
        print(f"{'bend [rad]':>10} " + " ".join(f"{n + ' T [N]':>14} {n + ' [mm]':>14}" for n in ROBOTS))
        a, b = (closed_form_deviation(n) for n in ROBOTS)
        for (th, ta, da), (_, tb, db) in zip(a, b):
            print(f"{th:>10.2f} {ta:>14.2f} {da:>14.4f} {tb:>14.3f} {db:>14.4f}")
        print()
        bench.keep(readme_table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
