"""Speed of the twin: real-time factor on one core, time to settle, the accuracy against
timestep and links per subsegment, and offscreen rendering frames per second.

    OMP_NUM_THREADS=1 .venv/bin/python -m bench.timing.twin_speed [--quick] [--save]

Targets: >= 100x real time at the default timestep while meeting the accuracy targets
(twin vs PCC tip RMS <= 1.5 %, max <= 4 %); >= 30 frames/s rendering at 640x480.
``--save`` keeps the README's table (bench/results/twin_speed.md); ``--quick``: short runs,
few sets, two rows of the study, a few frames (a smoke test).
"""

import time
from pathlib import Path

import numpy as np

from bench.common import Bench, parser
from tdcr_twin.pcc.sampling import random_tension_sets
from tdcr_twin.robot import preset
from tdcr_twin.sim.model import ModelOptions
from tdcr_twin.sim.twin import Twin
from tdcr_twin.validation.pcc import compare_twin_pcc

CAMERAS = ("cam_xz", "cam_yz", "cam_iso")


def real_time_factor(twin, rng, seconds=20.0, control_dt=0.05):
    """Simulated / wall time while tensions change every control period (as in training)."""
    wl = twin.ctrl_range[:, 1]
    steps = max(1, int(round(control_dt / twin.timestep_s)))
    n = int(seconds / control_dt)
    commands = [rng.uniform(0, 0.2, twin.n_tendons) * wl for _ in range(n)]
    twin.reset()
    t0 = time.perf_counter()
    for T in commands:
        twin.set_tensions(T)
        twin.step(steps)
    wall = time.perf_counter() - t0
    return n * steps * twin.timestep_s / wall, wall / (n * steps)


def ramp_trajectory(robot, options, seconds=3.0, control_dt=0.025):
    """Tip positions (n, 3) under smooth tension ramps (a tip speed of about 0.7 m/s)."""
    twin = Twin(robot, options)
    steps = max(1, int(round(control_dt / twin.timestep_s)))
    out = []
    for k in range(int(seconds / control_dt)):
        t = k * control_dt
        T = np.array([30 * np.sin(np.pi * t / 1.5) ** 2, 0, 10 * np.sin(np.pi * t / 3) ** 2, 0,
                      15 * np.sin(np.pi * t) ** 2, 0])
        twin.set_tensions(T)
        twin.step(steps)
        out.append(twin.tip_position())
    return np.array(out)


def readme_table(opts, dof, rtf, per_step_s, settle_s, settle_wall_s, dyn_mm, fps) -> str:
    """The README's table from the measured figures (medians; ``fps``: one per camera)."""
    return "\n".join([
        "| quantity | value | target |", "|---|---|---|",
        f"| real-time factor, default twin ({dof} dof, {opts.timestep_s * 1e3:g} ms step, tensions changing at "
        f"20 Hz) | {rtf:.0f}x ({per_step_s * 1e6:.0f} us per step) | >= 100x |",
        f"| settle from straight to < 1e-6 m/s | {settle_s:.1f} s simulated, {settle_wall_s * 1e3:.0f} ms wall "
        "(median) | |",
        f"| tip trajectory error from a 0.5 ms reference, fast tension ramps (about 0.7 m/s) | {dyn_mm:.1f} mm RMS | |",
        f"| offscreen rendering 640x480, with overlays and MP4 encoding | {min(fps):.0f}-{max(fps):.0f} frames/s "
        "| >= 30 |"])


def main(argv=None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--quick", action="store_true", help="short runs and few sets (a smoke test)")
    args = ap.parse_args(argv)
    q = args.quick
    with Bench("twin_speed", args) as bench:
        rng = np.random.default_rng(0)
        robot = preset("default")
        opts = ModelOptions()
        twin = Twin(robot, opts)
        rtf_s = 1.0 if q else 20.0
        real_time_factor(twin, rng, seconds=rtf_s / 10)  # warm-up
        runs = sorted(real_time_factor(twin, rng, seconds=rtf_s) for _ in range(3))
        rtf, per_step = runs[1]  # the median of three 20 s runs
        dof = twin.physics.model.nv
        print(f"default twin: {opts.links_per_subsegment} links per subsegment, {dof} dof, dt {opts.timestep_s} s")
        print(f"  real-time factor {rtf:.0f}x ({per_step * 1e6:.0f} us per step; runs "
              f"{', '.join(f'{r:.0f}x' for r, _ in runs)}), target >= 100x")
        sets = random_tension_sets(robot, np.random.default_rng(5), 3 if q else 20)
        times, walls = [], []
        for s in sets:
            twin.reset()
            twin.set_tensions(s.tensions_n)
            t0 = time.perf_counter()
            res = twin.settle(tol_m_s=1e-6)
            walls.append(time.perf_counter() - t0)
            times.append(res.time_s)
        print(f"  settle from straight to < 1e-6 m/s: median {np.median(times):.2f} s simulated, "
              f"{np.median(walls) * 1e3:.0f} ms wall (max {max(times):.2f} s / {max(walls) * 1e3:.0f} ms)")
        print()
        print("Accuracy and speed against timestep and links per subsegment (default arm, gravity on).")
        print("Statics: 24 sets, settled tip vs the Simpson PCC in % of length. Dynamics: tip trajectory under")
        print("tension ramps (about 0.7 m/s) vs the same model at dt = 0.5 ms, RMS in mm. RTF: tensions")
        print("changing at 20 Hz.")
        print(f"{'links':>5} {'dt [ms]':>8} {'tip RMS':>8} {'tip max':>8} {'dyn RMS':>8} {'RTF':>7}")
        sets = random_tension_sets(robot, np.random.default_rng(9), 3 if q else 24)
        default_dyn = None
        for m in (2,) if q else (1, 2, 3):
            reference = ramp_trajectory(robot, ModelOptions(links_per_subsegment=m, timestep_s=0.0005))
            for dt in (0.0125, 0.025) if q else (0.005, 0.0125, 0.025):
                options = ModelOptions(links_per_subsegment=m, timestep_s=dt)
                tw = Twin(robot, options)
                s = compare_twin_pcc(tw, robot, sets, moment_point="simpson").summary(robot.total_length_m)
                r, _ = real_time_factor(tw, rng, seconds=rtf_s / 2)
                dyn = np.sqrt(np.mean(np.sum((ramp_trajectory(robot, options) - reference) ** 2, axis=1))) * 1e3
                is_default = (m, dt) == (opts.links_per_subsegment, opts.timestep_s)
                default_dyn = dyn if is_default else default_dyn
                print(f"{m:>5d} {dt * 1e3:>8.1f} {s['tip_rms_pct']:>7.2f}% {s['tip_max_pct']:>7.2f}% {dyn:>7.1f} "
                      f"{r:>6.0f}x{'  <- default' if is_default else ''}")
        print()
        from tdcr_twin.sim.render import VideoRecorder

        stage = Twin(robot, scene=True)
        stage.set_tensions([20, 0, 5, 0, 12, 0])
        fps_all, frames = [], 10 if q else 120
        for camera in CAMERAS:
            path = Path("/tmp") / f"tdcr_bench_{camera}.mp4"
            with VideoRecorder(stage, path, camera=camera) as video:
                video.frame()
                t0 = time.perf_counter()
                for _ in range(frames):
                    stage.step(3)
                    video.frame(caption="bench")
                fps_all.append(frames / (time.perf_counter() - t0))
            print(f"rendering 640x480 {camera}: {fps_all[-1]:.0f} frames/s (render + overlays + MP4 encode), "
                  "target >= 30")
        bench.keep(readme_table(opts, dof, rtf, per_step, np.median(times), np.median(walls), default_dyn, fps_all))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
