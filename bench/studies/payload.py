"""Unknown tip payload: a mass hung on the tip in the middle of a run, on the nominal twin, for
every controller. Per arm two runs: its path (eq. 15 on `default`, eq. 17 on `long`), the
mass added at half its duration; and a hold of the path's point at a quarter of its duration
(a bent arm: eq. 15 starts on the upright arm's axis, where a tip load only presses along it)
for ``HOLD_S``, the mass added after ``HOLD_PAYLOAD_S``. Each runs twice from the same start, without and with
``--mass-g`` (``TwinPlant.set_payload``: the arm's state is kept, so the load arrives as a
step). Nobody tuned for it: the controllers do not know the mass or when it comes.

    OMP_NUM_THREADS=1 .venv/bin/python -m bench.studies.payload [--arms default,long] [--mass-g 50]
        [--controllers fixed,fuzzy,fixed-paper,fuzzy-paper,drl,online-jacobian] [--workers 2] [--save]

Per controller: the RMSE of the tip-error norm without the payload, and with it over the
second half (the payload's); the payload's peak effect (the largest distance between the two
runs' tips: the sag it caused before the loop caught it); the time to recover, from the
payload until the loaded run's tip error stays within ``RECOVER_M`` of the unloaded run's at
the same time for ``RECOVER_HOLD_S`` ("never" if it does not before the path ends: on a fast
path a heavier tip also follows differently, which the error says and the tips' distance
overstates).
"""

from __future__ import annotations

import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from bench.common import Bench, comma_list, parser, split_controller
from tdcr_twin.control import build_controller
from tdcr_twin.control.baselines import make_controller
from tdcr_twin.rig.cascade_plant import variant_plant
from tdcr_twin.robot import preset
from tdcr_twin.tasks.plants import PlantVariant
from tdcr_twin.tasks.trajectories import eq15, eq17

PATHS = {"default": eq15, "long": eq17}
CONTROLLERS = ("fixed", "fuzzy", "fixed-paper", "fuzzy-paper", "drl", "online-jacobian")
RECOVER_M = 0.001  # the loaded run's error at most this above the unloaded run's [m] ...
RECOVER_HOLD_S = 0.5  # ... for this long [s]: recovered
HOLD_S, HOLD_PAYLOAD_S = 6.0, 1.0  # the hold's length and when the mass comes [s]


def recovery_s(t_s, excess_m, t_payload_s: float) -> float:
    """The time from ``t_payload_s`` until ``excess_m`` (the loaded run's tip error less the
    unloaded run's, per sample at ``t_s``) stays below ``RECOVER_M`` for ``RECOVER_HOLD_S`` (inf
    if it does not before the samples end)."""
    t, d = np.asarray(t_s, float), np.asarray(excess_m, float)
    after = t >= t_payload_s - 1e-12
    t, d = t[after], d[after]
    start = None
    for ti, di in zip(t, d):
        if di < RECOVER_M:
            start = ti if start is None else start
            if ti - start >= RECOVER_HOLD_S - 1e-9:
                return float(start - t_payload_s)
        else:
            start = None
    return float("inf")


def pair_job(job) -> dict:
    """The two runs of one controller (worker process): without and with the payload."""
    from tdcr_twin.tasks.evaluation import track

    from tdcr_twin.tasks.trajectories import point_to_point

    arm, name, mass_kg, kind = job
    robot, traj = preset(arm), PATHS[arm]()
    base, law = split_controller(name)
    tuner, params = make_controller(base, arm, "twin", law=law)
    k_payload = int(round(0.5 * traj.duration_s / params.dt_s))
    if kind == "hold":
        point = traj.position([0.25 * traj.duration_s])[0]  # bent (eq. 15 starts on the upright arm's axis)
        traj = point_to_point(np.array([point, point]), move_s=HOLD_S, dwell_s=0.0, name="hold")
        k_payload = int(round(HOLD_PAYLOAD_S / params.dt_s))
    t0 = time.perf_counter()
    runs = []
    for mass in (0.0, mass_kg):
        plant = variant_plant(PlantVariant(), robot, dt_s=params.dt_s)

        def on_step(k, ref, m, plant=plant, mass=mass):
            if k == k_payload and mass > 0:
                plant.set_payload(mass)

        runs.append(track(build_controller(robot, params), tuner, plant, traj, on_step=on_step))
    free, loaded = runs
    t_payload = free.time_s[k_payload]
    err = np.linalg.norm(loaded.tip_m - loaded.reference_m, axis=1)
    after = loaded.time_s > t_payload
    n = min(len(free.time_s), len(loaded.time_s))
    distance = np.linalg.norm(loaded.tip_m[:n] - free.tip_m[:n], axis=1)
    excess = err[:n] - np.linalg.norm(free.tip_m[:n] - free.reference_m[:n], axis=1)
    return {"arm": arm, "controller": name, "run": traj.name, "rmse_free_mm": free.metrics["rmse_m"]["norm"] * 1e3,
            "rmse_after_mm": float(np.sqrt(np.mean(err[after] ** 2)) * 1e3) if after.any() else float("nan"),
            "peak_mm": float(distance[loaded.time_s[:n] > t_payload].max() * 1e3) if n else float("nan"),
            "recovery_s": recovery_s(loaded.time_s[:n], excess, t_payload), "tracked": loaded.metrics["tracked"],
            "wall_s": time.perf_counter() - t0}


def main(argv=None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--arms", default="default,long", help="eq. 15 on `default`, eq. 17 on `long` (comma-separated)")
    ap.add_argument("--controllers", default=",".join(CONTROLLERS), help="comma-separated, of " + ", ".join(CONTROLLERS))
    ap.add_argument("--mass-g", type=float, default=50.0, help="the payload [g] (> 0)")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    args = ap.parse_args(argv)
    arms = comma_list(ap, args.arms, PATHS, "arm")
    names = comma_list(ap, args.controllers, CONTROLLERS, "controller")
    if not (np.isfinite(args.mass_g) and args.mass_g > 0) or args.workers < 1:
        ap.error("--mass-g must be > 0 and --workers >= 1")
    jobs = [(arm, name, args.mass_g / 1e3, kind) for arm in arms for kind in ("path", "hold") for name in names]
    with Bench("payload", args) as bench:
        with ProcessPoolExecutor(args.workers) as pool:
            rows = list(pool.map(pair_job, jobs))
        with bench.table():
            print(f"payload {args.mass_g:g} g at half the path and after {HOLD_PAYLOAD_S:g} s of a {HOLD_S:g} s hold of "
                  f"its point at a quarter, nominal twin; recovered: the tip error at most "
                  f"{RECOVER_M * 1e3:g} mm above the run's without it for {RECOVER_HOLD_S:g} s")
            print(f"{'run':<5} {'robot':<8} {'controller':<16} {'RMSE, no payload':>17} {'RMSE after it':>14} "
                  f"{'peak effect':>12} {'recovered in':>13} {'tracked':>8}")
            for r in rows:
                rec = "never" if not np.isfinite(r["recovery_s"]) else f"{r['recovery_s']:.2f} s"
                print(f"{r['run']:<5} {r['arm']:<8} {r['controller']:<16} {r['rmse_free_mm']:>15.2f}mm "
                      f"{r['rmse_after_mm']:>12.2f}mm {r['peak_mm']:>10.2f}mm {rec:>13} {str(r['tracked']):>8}")
        bench.footer()
    print(f"{len(rows)} pairs of runs, {sum(r['wall_s'] for r in rows):.0f} s of runs", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
