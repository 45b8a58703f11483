"""Speed of the twin: real-time factor on one core, time to settle, the accuracy against
timestep and links per subsegment, and offscreen rendering frames per second.

    .venv/bin/python bench/twin_speed.py

Targets: >= 100x real time at the default timestep while meeting the accuracy targets
(twin vs PCC tip RMS <= 1.5 %, max <= 4 %); >= 30 frames/s rendering at 640x480.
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

from tdcr_twin.model import ModelOptions  # noqa: E402
from tdcr_twin.robot import preset  # noqa: E402
from tdcr_twin.twin import Twin  # noqa: E402
from tdcr_twin.validation import compare_twin_pcc, random_tension_sets  # noqa: E402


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


def main():
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                            epilog="no options: it runs the whole benchmark and prints its tables").parse_args()
    t_start = time.perf_counter()
    rng = np.random.default_rng(0)
    robot = preset("default")
    opts = ModelOptions()
    twin = Twin(robot, opts)
    real_time_factor(twin, rng, seconds=2.0)  # warm-up
    runs = sorted(real_time_factor(twin, rng) for _ in range(3))
    rtf, per_step = runs[1]  # the median of three 20 s runs
    print(f"default twin: {opts.links_per_subsegment} links per subsegment, {twin._m.nv} dof, dt {opts.timestep_s} s")
    print(f"  real-time factor {rtf:.0f}x ({per_step * 1e6:.0f} us per step; runs {', '.join(f'{r:.0f}x' for r, _ in runs)}), "
          "target >= 100x")
    sets = random_tension_sets(robot, np.random.default_rng(5), 20)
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
    sets = random_tension_sets(robot, np.random.default_rng(9), 24)
    for m in (1, 2, 3):
        reference = ramp_trajectory(robot, ModelOptions(links_per_subsegment=m, timestep_s=0.0005))
        for dt in (0.005, 0.0125, 0.025):
            options = ModelOptions(links_per_subsegment=m, timestep_s=dt)
            tw = Twin(robot, options)
            s = compare_twin_pcc(tw, robot, sets, moment_point="simpson").summary(robot.total_length_m)
            r, _ = real_time_factor(tw, rng, seconds=10.0)
            dyn = np.sqrt(np.mean(np.sum((ramp_trajectory(robot, options) - reference) ** 2, axis=1))) * 1e3
            mark = "  <- default" if (m, dt) == (opts.links_per_subsegment, opts.timestep_s) else ""
            print(f"{m:>5d} {dt * 1e3:>8.1f} {s['tip_rms_pct']:>7.2f}% {s['tip_max_pct']:>7.2f}% {dyn:>7.1f} "
                  f"{r:>6.0f}x{mark}")
    print()
    from tdcr_twin.render import VideoRecorder

    stage = Twin(robot, scene=True)
    stage.set_tensions([20, 0, 5, 0, 12, 0])
    for camera in ("cam_xz", "cam_yz", "cam_iso"):
        path = Path("/tmp") / f"tdcr_bench_{camera}.mp4"
        with VideoRecorder(stage, path, camera=camera) as video:
            video.frame()
            t0 = time.perf_counter()
            for _ in range(120):
                stage.step(3)
                video.frame(caption="bench")
            fps = 120 / (time.perf_counter() - t0)
        print(f"rendering 640x480 {camera}: {fps:.0f} frames/s (render + overlays + MP4 encode), target >= 30")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"wall time {time.perf_counter() - t_start:.1f} s, peak memory {peak:.0f} MiB")


if __name__ == "__main__":
    main()
