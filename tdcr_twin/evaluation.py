"""Closed-loop tracking runs and their metrics (eq. 16), the same protocol for every
controller and plant:

1. pre-roll: hold the reference at the path's first point until the tip is within
   ``settle_tol_m`` (1 mm) or ``preroll_timeout_s`` passes (reported);
2. the path runs for its duration; only this part counts in the RMSE, unless
   ``from_rest`` is set, which counts the approach from the straight arm too.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field

import numpy as np

from .control.mtj import MTJController
from .control.tuners import agent_state
from .trajectories import Trajectory

__all__ = ["HELD_OUT_SEED", "TrackingResult", "held_out_draws", "track"]

HELD_OUT_SEED = 2024  # of the transfer table's held-out twins


def held_out_draws(n_tendons: int, n: int, seed: int = HELD_OUT_SEED) -> list[dict]:
    """The transfer table's held-out twins (``Twin.set_parameters`` keywords), outside the
    training ranges (damping scale 0.5-2, tendon friction 0-2 N): damping scale in 0.25-0.5
    or 2-4 (either side equally likely), friction 2-4 N per tendon; the same ``n`` draws for
    a seed wherever they are used (bench/transfer.py, training/sweep.py)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        low_side = rng.random() < 0.5
        damping = rng.uniform(0.25, 0.5) if low_side else rng.uniform(2.0, 4.0)
        out.append({"damping_scale": damping, "tendon_friction_n": rng.uniform(2.0, 4.0, n_tendons)})
    return out


@dataclass
class TrackingResult:
    """Time series (n,) / (n, k) of the counted part of the run, and the metrics."""

    time_s: np.ndarray
    reference_m: np.ndarray
    tip_m: np.ndarray
    tensions_n: np.ndarray
    gains: np.ndarray
    preroll_s: float
    preroll_converged: bool
    metrics: dict = field(default_factory=dict)

    def compute_metrics(self, floor_n: float, limit_n: float) -> dict:
        e = self.reference_m - self.tip_m
        rmse = np.sqrt(np.mean(e**2, axis=0))
        norm = np.linalg.norm(e, axis=1)
        self.metrics = {
            "rmse_m": {"x": float(rmse[0]), "y": float(rmse[1]), "z": float(rmse[2]),
                       "norm": float(np.sqrt(np.mean(norm**2)))},  # eq. 16
            "max_error_m": float(norm.max()),
            "tension_min_n": float(self.tensions_n.min()),
            "tension_max_n": float(self.tensions_n.max()),
            "tensions_within_limits": bool(self.tensions_n.min() >= floor_n - 1e-9
                                           and self.tensions_n.max() <= limit_n + 1e-9),
            "preroll_s": self.preroll_s,
            "preroll_converged": self.preroll_converged,
        }
        return self.metrics


def track(controller: MTJController, tuner, plant, trajectory: Trajectory, *, duration_s: float | None = None,
          settle_tol_m: float = 1e-3, preroll_timeout_s: float = 20.0, from_rest: bool = False,
          progress: bool = False, on_step=None) -> TrackingResult:
    """Run ``controller`` with gains from ``tuner`` on ``plant`` along ``trajectory``.

    ``on_step(k, reference, measurement)`` is called after every control period (for video).
    """
    dt = plant.dt_s
    if abs(controller.params.dt_s - dt) > 1e-12:
        raise ValueError(f"controller period {controller.params.dt_s} s differs from the plant's {dt} s")
    duration = trajectory.duration_s if duration_s is None else float(duration_s)
    if not duration > 0:
        raise ValueError(f"duration must be > 0, got {duration}")
    controller.reset()
    tuner.reset()
    m = plant.reset()
    rows = []

    def control(ref, ref_vel):
        nonlocal m
        e = ref - m.tip_m
        state = agent_state(m.tip_m, e, m.tensions_n)
        edot = ref_vel - controller.velocity
        g = tuner.gains(state, edot)
        T = controller.step(m.tip_m, m.tendon_lengths_m, ref, ref_vel, g)
        m = plant.apply(T)
        return T, g

    start, start_vel = trajectory.sample([0.0])
    start, start_vel = start[0], np.zeros(3)
    t_pre = 0.0
    converged = False
    while t_pre < preroll_timeout_s:
        T, g = control(start, start_vel)
        t_pre += dt
        if from_rest:
            rows.append((t_pre, start, plant.true_tip_m, T, g.as_vector()))  # end of the period, as below
        if np.linalg.norm(plant.true_tip_m - start) < settle_tol_m:
            converged = True
            break
    n = int(round(duration / dt))
    t0 = t_pre if from_rest else 0.0
    for k in range(n):
        t = (k + 1) * dt
        ref, ref_vel = trajectory.sample([t])
        T, g = control(ref[0], ref_vel[0])
        rows.append((t0 + t, ref[0], plant.true_tip_m, T, g.as_vector()))
        if on_step is not None:
            on_step(k, ref[0], m)
        if progress and (k % max(1, n // 20) == 0 or k == n - 1):
            print(f"\r  {trajectory.name}: {100 * (k + 1) / n:5.1f} %", end="", file=sys.stderr, flush=True)
    if progress:
        print(file=sys.stderr)
    t, ref, tip, T, G = (np.array([r[i] for r in rows]) for i in range(5))
    res = TrackingResult(t, ref, tip, T, G, t_pre, converged)
    res.compute_metrics(controller.slack.floor_n, controller.slack.limit_n)
    return res


def write_outputs(res: TrackingResult, out_dir, *, title: str) -> dict:
    """Results table (Markdown and JSON), time series (CSV) and the plots of the paper's
    Figures 9 and 13 (gains over time, tensions, position against reference per axis, error)."""
    import json
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    m = res.metrics
    header = ["t_s", "ref_x_m", "ref_y_m", "ref_z_m", "tip_x_m", "tip_y_m", "tip_z_m"]
    header += [f"T{i + 1}_n" for i in range(res.tensions_n.shape[1])]
    header += [f"{g}_{a}" for g in ("kp", "ki", "kd") for a in "xyz"]
    table = np.column_stack([res.time_s, res.reference_m, res.tip_m, res.tensions_n, res.gains])
    np.savetxt(out / "timeseries.csv", table, delimiter=",", header=",".join(header), comments="", fmt="%.6g")
    (out / "metrics.json").write_text(json.dumps(m, indent=2))
    r = m["rmse_m"]
    (out / "results.md").write_text(
        f"# {title}\n\n| RMSE x [mm] | RMSE y [mm] | RMSE z [mm] | RMSE norm [mm] | max error [mm] | tensions [N] |\n"
        f"|---|---|---|---|---|---|\n| {r['x'] * 1e3:.2f} | {r['y'] * 1e3:.2f} | {r['z'] * 1e3:.2f} | "
        f"{r['norm'] * 1e3:.2f} | {m['max_error_m'] * 1e3:.2f} | {m['tension_min_n']:.1f} - {m['tension_max_n']:.1f} |\n\n"
        f"Pre-roll {m['preroll_s']:.2f} s ({'converged' if m['preroll_converged'] else 'timed out'}).\n")
    fig, ax = plt.subplots(2, 3, figsize=(15, 7.5), constrained_layout=True)
    t = res.time_s
    for i, a in enumerate("xyz"):
        ax[0, i].plot(t, res.reference_m[:, i] * 1e3, "k--", lw=1, label="reference")
        ax[0, i].plot(t, res.tip_m[:, i] * 1e3, lw=1.2, label="tip")
        ax[0, i].set_ylabel(f"{a} [mm]")
        ax[0, i].set_xlabel("t [s]")
        ax[0, i].grid(alpha=0.3)
    ax[0, 0].legend()
    for j, g in enumerate(("K_P", "K_I", "K_D")):
        for i, a in enumerate("xyz"):
            ax[1, 0].plot(t, res.gains[:, 3 * j + i], lw=1, label=f"{g},{a}")
    ax[1, 0].set_title("gains")
    ax[1, 0].legend(fontsize=7, ncol=3)
    ax[1, 1].plot(t, res.tensions_n, lw=1)
    ax[1, 1].set_title("tendon tensions [N]")
    ax[1, 1].legend([f"T{i + 1}" for i in range(res.tensions_n.shape[1])], fontsize=7, ncol=3)
    ax[1, 2].plot(t, np.linalg.norm(res.reference_m - res.tip_m, axis=1) * 1e3, lw=1)
    ax[1, 2].set_title("tip error [mm]")
    for a in ax[1]:
        a.set_xlabel("t [s]")
        a.grid(alpha=0.3)
    fig.suptitle(f"{title}: RMSE {r['norm'] * 1e3:.1f} mm")
    fig.savefig(out / "tracking.png", dpi=100)
    plt.close(fig)
    return {"csv": out / "timeseries.csv", "png": out / "tracking.png", "md": out / "results.md"}


def run_tracking(robot, tuner, plant_name: str, trajectory: Trajectory, out_dir, *, label: str,
                 params=None, duration_s: float | None = None, from_rest: bool = False, video: bool = False,
                 camera: str = "cam_iso", progress: bool = True) -> dict:
    """One evaluation run with its outputs: ``track`` on a fresh ``pcc`` or ``twin`` plant,
    then ``write_outputs`` (table, time series, plots) and, on the twin with ``video``, an MP4
    of the run with the reference path drawn. ``params``: the MTJ parameters (default: those
    the baselines were tuned with). Returns the result, its metrics and the written files."""
    from pathlib import Path

    from .control.baselines import baseline_params
    from .plants import PCCPlant, TwinPlant

    params = baseline_params() if params is None else params
    out = Path(out_dir)
    if plant_name not in ("pcc", "twin"):
        raise ValueError(f"plant must be 'pcc' or 'twin', got {plant_name!r}")
    recorder, on_step = None, None
    if plant_name == "pcc":
        plant = PCCPlant(robot, dt_s=params.dt_s)
    elif video:
        from .render import VideoRecorder
        from .twin import Twin

        plant = TwinPlant(Twin(robot, scene=True), dt_s=params.dt_s)
        path = trajectory.position(np.linspace(0, duration_s or trajectory.duration_s, 400))
        out.mkdir(parents=True, exist_ok=True)
        recorder = VideoRecorder(plant.twin, out / "tracking.mp4", camera=camera, fps=1.0 / params.dt_s)

        def on_step(k, ref, m):
            recorder.frame(reference=path, target=ref, caption=f"{label}, twin")
    else:
        plant = TwinPlant(robot, dt_s=params.dt_s)
    if progress:
        print(f"tracking {trajectory.name} with {label} on the {plant_name} plant ...", file=sys.stderr)
    try:
        res = track(MTJController(robot, params), tuner, plant, trajectory, duration_s=duration_s,
                    from_rest=from_rest, progress=progress, on_step=on_step)
    finally:
        if recorder is not None:
            recorder.close()
    files = write_outputs(res, out, title=f"{label} on the {plant_name} plant, {trajectory.name}")
    if recorder is not None:
        files["mp4"] = out / "tracking.mp4"
    return {"result": res, "metrics": res.metrics, "files": files}
