"""Closed-loop tracking runs and their metrics (eq. 16), the same protocol for every
controller and plant:

1. pre-roll: hold the reference at the path's first point until the tip has stayed within
   ``settle_tol_m`` (1 mm) of it for ``settle_hold_s`` (0.5 s, as ``hardware.run`` holds it: a
   tip swinging through the point, or hunting about it, has not settled there) or
   ``preroll_timeout_s`` passes (reported);
2. the path runs for its duration; only this part counts in the RMSE, unless
   ``from_rest`` is set, which counts the approach from the straight arm too.

The verdict (``metrics["tracked"]``, ``metrics["problems"]``): a run did not track when any
of these holds (thresholds: the constants below, keyword arguments of ``compute_metrics``):

- ``preroll_timed_out``: the pre-roll ended at ``preroll_timeout_s`` without the tip having
  settled at the path's first point;
- ``diverged``: a tip position or tension is not finite, or the plant failed (the twin's
  simulation became non-finite, the PCC statics did not converge: the run stops there), or
  the tip error exceeded ``max(DIVERGED_MIN_ERROR_M, DIVERGED_PATH_FRACTION * path size)``
  at some counted sample, the path size being the diagonal of the bounding box of the
  counted reference (50 mm, or half the path's size: a tip that far off is not following);
- ``inaccurate``: the RMSE (eq. 16) exceeded ``max(INACCURATE_MIN_RMSE_M,
  INACCURATE_PATH_FRACTION * path size)`` (5 mm, or a tenth of the path's size: 42 mm on
  eq. 17's 0.15 m-radius circle, 50 mm on eq. 15): a tip that stays near the path but that
  far from it on average does not follow it either;
- ``saturated``: in more than ``SATURATED_SHARE`` (10 %) of the counted control periods some
  tension was at the working limit (the controller asked for more than the arm can give).
  The floor does not count: the slack handling puts the lowest tendon of every segment at
  the floor in every period by design.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field

import numpy as np

from ..control.baselines import baseline_params
from ..control import build_controller
from ..control.mtj import MTJController
from ..control.online_jacobian import OnlineJacobianController
from ..control.tuners import agent_state
from ..pcc.statics import StaticsConvergenceError
from .plants import PCCPlant, TwinPlant
from .trajectories import Trajectory

__all__ = ["DIVERGED_MIN_ERROR_M", "DIVERGED_PATH_FRACTION", "HELD_OUT_SEED", "INACCURATE_MIN_RMSE_M",
           "INACCURATE_PATH_FRACTION", "SATURATED_SHARE", "TrackingResult",
           "held_out_draws", "track"]

HELD_OUT_SEED = 2024  # of the transfer table's held-out twins
DIVERGED_MIN_ERROR_M = 0.05  # diverged: tip error above max(this, DIVERGED_PATH_FRACTION * path size) [m]
DIVERGED_PATH_FRACTION = 0.5
INACCURATE_MIN_RMSE_M = 0.005  # inaccurate: RMSE above max(this, INACCURATE_PATH_FRACTION * path size) [m]
INACCURATE_PATH_FRACTION = 0.1
SATURATED_SHARE = 0.1  # saturated: some tension at the working limit in more than this share of the periods


def held_out_draws(n_tendons: int, n: int, seed: int = HELD_OUT_SEED) -> list[dict]:
    """The transfer table's held-out twins (``Twin.set_parameters`` keywords), outside the
    training ranges (damping scale 0.5-2, tendon friction 0-2 N): damping scale in 0.25-0.5
    or 2-4 (either side equally likely), friction 2-4 N per tendon; the same ``n`` draws for
    a seed wherever they are used (bench/studies/transfer.py, training/sweep.py)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        low_side = rng.random() < 0.5
        damping = rng.uniform(0.25, 0.5) if low_side else rng.uniform(2.0, 4.0)
        out.append({"damping_scale": damping, "tendon_friction_n": rng.uniform(2.0, 4.0, n_tendons)})
    return out


@dataclass
class TrackingResult:
    """Time series (n,) / (n, k) of the counted part of the run, and the metrics.

    preroll_error_m: tip distance from the path's first point when the pre-roll ended [m]
    (None if unknown); failure: why the plant stopped the run early (None if it did not),
    failed_in_preroll: whether that was before the path began."""

    time_s: np.ndarray
    reference_m: np.ndarray
    tip_m: np.ndarray
    tensions_n: np.ndarray
    gains: np.ndarray
    preroll_s: float
    preroll_converged: bool
    metrics: dict = field(default_factory=dict)
    preroll_error_m: float | None = None
    failure: str | None = None
    failed_in_preroll: bool = False

    def compute_metrics(self, floor_n: float, limit_n: float, *, diverged_min_error_m: float = DIVERGED_MIN_ERROR_M,
                        diverged_path_fraction: float = DIVERGED_PATH_FRACTION,
                        inaccurate_min_rmse_m: float = INACCURATE_MIN_RMSE_M,
                        inaccurate_path_fraction: float = INACCURATE_PATH_FRACTION,
                        saturated_share: float = SATURATED_SHARE) -> dict:
        """RMSE (eq. 16), max error, tension range, and the verdict of the module docstring:
        ``tracked`` and ``problems`` ({"preroll_timed_out" | "diverged" | "inaccurate" |
        "saturated": message})."""
        n = len(self.time_s)
        e = self.reference_m - self.tip_m
        norm = np.linalg.norm(e, axis=1)
        nan = float("nan")
        with np.errstate(invalid="ignore"):
            rmse = np.sqrt(np.mean(e**2, axis=0)) if n else np.full(3, nan)
            at_limit = np.any(self.tensions_n >= limit_n - 1e-9, axis=1)
        finite = bool(np.all(np.isfinite(self.tip_m)) and np.all(np.isfinite(self.tensions_n)))
        size = float(np.linalg.norm(self.reference_m.max(axis=0) - self.reference_m.min(axis=0))) if n else 0.0
        bound = max(diverged_min_error_m, diverged_path_fraction * size)
        max_error = float(norm.max()) if n else nan
        limit_share = float(at_limit.mean()) if n else 0.0
        t_min = float(self.tensions_n.min()) if n else nan
        t_max = float(self.tensions_n.max()) if n else nan
        problems = {}
        if not (self.preroll_converged or self.failed_in_preroll):
            problems["preroll_timed_out"] = (
                f"pre-roll timed out after {self.preroll_s:.1f} s: the tip did not reach the path's first point"
                if self.preroll_error_m is None else f"pre-roll timed out: after {self.preroll_s:.1f} s the tip "
                f"was still {self.preroll_error_m * 1e3:.1f} mm from the path's first point")
        if self.failure is not None:
            problems["diverged"] = f"diverged: {self.failure}"
        elif not finite:
            problems["diverged"] = "diverged: non-finite tip positions or tensions"
        elif n and not max_error <= bound:
            problems["diverged"] = (f"diverged: the tip error reached {max_error * 1e3:.0f} mm, beyond "
                                    f"{bound * 1e3:.0f} mm (the larger of {diverged_min_error_m * 1e3:g} mm and "
                                    f"{diverged_path_fraction:g} x the path's size, {size * 1e3:.0f} mm)")
        rmse_norm = float(np.sqrt(np.mean(norm**2))) if n else nan
        rmse_bound = max(inaccurate_min_rmse_m, inaccurate_path_fraction * size)
        if n and "diverged" not in problems and not rmse_norm <= rmse_bound:
            problems["inaccurate"] = (f"inaccurate: the RMSE was {rmse_norm * 1e3:.1f} mm, beyond {rmse_bound * 1e3:.1f} mm "
                                      f"(the larger of {inaccurate_min_rmse_m * 1e3:g} mm and {inaccurate_path_fraction:g} "
                                      f"x the path's size, {size * 1e3:.0f} mm)")
        if limit_share > saturated_share:
            problems["saturated"] = (f"saturated: a tension was at the working limit ({limit_n:g} N) in "
                                     f"{limit_share:.0%} of the control periods (more than {saturated_share:.0%})")
        self.metrics = {
            "rmse_m": {"x": float(rmse[0]), "y": float(rmse[1]), "z": float(rmse[2]),
                       "norm": rmse_norm},  # eq. 16
            "max_error_m": max_error,
            "tension_min_n": t_min,
            "tension_max_n": t_max,
            "tensions_within_limits": bool(n and t_min >= floor_n - 1e-9 and t_max <= limit_n + 1e-9),
            "preroll_s": self.preroll_s,
            "preroll_converged": self.preroll_converged,
            "preroll_error_m": self.preroll_error_m,
            "path_size_m": size,
            "divergence_bound_m": bound,
            "rmse_bound_m": rmse_bound,
            "diverged": "diverged" in problems,
            "inaccurate": "inaccurate" in problems,
            "limit_share": limit_share,
            "saturated": "saturated" in problems,
            "tracked": not problems,
            "problems": problems,
        }
        return self.metrics


VIDEO_FRAME_S = 0.05  # the rollout video's frame period [s] (a frame every whole number of control periods)


def track(controller: MTJController | OnlineJacobianController, tuner, plant, trajectory: Trajectory, *, duration_s: float | None = None,
          settle_tol_m: float = 1e-3, settle_hold_s: float = 0.5, preroll_timeout_s: float = 20.0,
          from_rest: bool = False, progress: bool = False, on_step=None) -> TrackingResult:
    """Run ``controller`` with gains from ``tuner`` on ``plant`` along ``trajectory``.

    ``on_step(k, reference, measurement)`` is called after every control period (for video).
    A plant that fails (``FloatingPointError`` from the twin, ``StaticsConvergenceError``
    from the PCC statics) ends the run there: the result holds the samples so far and its
    metrics say ``diverged``.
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
        T = controller.step(m.tip_m, m.tendon_lengths_m, ref, ref_vel, g, m.tip_age_s)
        m = plant.apply(T)
        return T, g

    start, start_vel = trajectory.sample([0.0])
    start, start_vel = start[0], np.zeros(3)
    if not (np.isfinite(settle_hold_s) and settle_hold_s >= 0):
        raise ValueError(f"settle_hold_s must be a finite time >= 0 [s], got {settle_hold_s!r}")
    t_pre = near_s = 0.0  # near_s: how long the tip has been within settle_tol_m
    k_pre, k_pre_max = 0, int(np.ceil(preroll_timeout_s / dt - 1e-9))  # whole periods (no drift in a sum of dt)
    converged = False
    pre_error, failure, stage = None, None, "in the pre-roll"
    n = int(round(duration / dt))
    try:
        while k_pre < k_pre_max:
            stage = f"in the pre-roll at {t_pre + dt:.2f} s"
            T, g = control(start, start_vel)
            k_pre += 1
            t_pre = k_pre * dt
            if from_rest:
                rows.append((t_pre, start, plant.true_tip_m, T, g.as_vector()))  # end of the period, as below
            pre_error = float(np.linalg.norm(plant.true_tip_m - start))
            near_s = near_s + dt if pre_error < settle_tol_m else 0.0
            if near_s >= settle_hold_s - 1e-9 and pre_error < settle_tol_m:
                converged = True
                break
        t0 = t_pre if from_rest else 0.0
        for k in range(n):
            t = (k + 1) * dt
            stage = f"at t = {t:.2f} s of the path"
            ref, ref_vel = trajectory.sample([t])
            T, g = control(ref[0], ref_vel[0])
            rows.append((t0 + t, ref[0], plant.true_tip_m, T, g.as_vector()))
            if on_step is not None:
                on_step(k, ref[0], m)
            if progress and (k % max(1, n // 20) == 0 or k == n - 1):
                print(f"\r  {trajectory.name}: {100 * (k + 1) / n:5.1f} %", end="", file=sys.stderr, flush=True)
    except (FloatingPointError, StaticsConvergenceError) as exc:
        failure = f"the {type(plant).__name__} failed {stage}: {exc}"
    if progress:
        print(file=sys.stderr)
    nt = controller.robot.n_tendons
    shapes = ((), (3,), (3,), (nt,), (9,))
    t, ref, tip, T, G = (np.array([r[i] for r in rows]).reshape(-1, *s) for i, s in enumerate(shapes))
    res = TrackingResult(t, ref, tip, T, G, t_pre, converged, preroll_error_m=pre_error, failure=failure,
                         failed_in_preroll=failure is not None and stage.startswith("in the pre-roll"))
    res.compute_metrics(controller.slack.floor_n, controller.slack.limit_n)
    return res


def write_outputs(res: TrackingResult, out_dir, *, title: str, problems: dict[str, str] | None = None,
                  verdict: str | None = None) -> dict:
    """Results table (Markdown and JSON), time series (CSV) and the plots of the paper's
    Figures 9 and 13 (gains over time, tensions, position against reference per axis, error).

    results.md ends with ``Verdict: {verdict}``, then ``problems`` ({name: message}, default
    the tracking verdict's, ``res.metrics["problems"]``) one per line. ``verdict`` is the
    caller's sentence, naming its tool and what its exit status says (default, ``tdcr-twin
    track``'s: "tracked", or with problems "**did not track** (`tdcr-twin track` exits with
    status 4)"); ``python -m hardware.run`` passes its own, with every problem of its
    summary.json."""
    import json
    from pathlib import Path


    from ..plots import gain_panels, subplots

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
    problems = m["problems"] if problems is None else problems
    if verdict is None:
        verdict = "**did not track** (`tdcr-twin track` exits with status 4)" if problems else "tracked"
    (out / "results.md").write_text(
        f"# {title}\n\n| RMSE x [mm] | RMSE y [mm] | RMSE z [mm] | RMSE norm [mm] | max error [mm] | tensions [N] |\n"
        f"|---|---|---|---|---|---|\n| {r['x'] * 1e3:.2f} | {r['y'] * 1e3:.2f} | {r['z'] * 1e3:.2f} | "
        f"{r['norm'] * 1e3:.2f} | {m['max_error_m'] * 1e3:.2f} | {m['tension_min_n']:.1f} - {m['tension_max_n']:.1f} |\n\n"
        f"Pre-roll {m['preroll_s']:.2f} s ({'converged' if m['preroll_converged'] else 'timed out'}).\n\n"
        + f"Verdict: {verdict}" + (":\n\n" + "".join(f"- {msg}\n" for msg in problems.values()) if problems else ".\n"))
    fig, ax = subplots(2, 3, figsize=(15, 7.5), constrained_layout=True)
    t = res.time_s
    for i, a in enumerate("xyz"):
        ax[0, i].plot(t, res.reference_m[:, i] * 1e3, "k--", lw=1, label="reference")
        ax[0, i].plot(t, res.tip_m[:, i] * 1e3, lw=1.2, label="tip")
        ax[0, i].set_ylabel(f"{a} [mm]")
        ax[0, i].set_xlabel("t [s]")
        ax[0, i].grid(alpha=0.3)
    ax[0, 0].legend()
    spec = ax[1, 0].get_subplotspec()  # one small panel per gain group: K_D is 100 times smaller than K_I
    ax[1, 0].remove()
    gain_panels(fig, spec, t, res.gains)
    ax[1, 1].plot(t, res.tensions_n, lw=1)
    ax[1, 1].set_title("tendon tensions [N]")
    ax[1, 1].legend([f"T{i + 1}" for i in range(res.tensions_n.shape[1])], fontsize=7, ncol=3)
    ax[1, 2].plot(t, np.linalg.norm(res.reference_m - res.tip_m, axis=1) * 1e3, lw=1)
    ax[1, 2].set_title("tip error [mm]")
    for a in ax[1, 1:]:
        a.set_xlabel("t [s]")
        a.grid(alpha=0.3)
    verdict = "" if m["tracked"] else f" - did not track: {', '.join(k.replace('_', ' ') for k in m['problems'])}"
    fig.suptitle(f"{title}: RMSE {r['norm'] * 1e3:.1f} mm{verdict}")
    fig.savefig(out / "tracking.png", dpi=100)
    return {"csv": out / "timeseries.csv", "png": out / "tracking.png", "md": out / "results.md"}


def run_tracking(robot, tuner, plant_name: str, trajectory: Trajectory, out_dir, *, label: str,
                 params=None, duration_s: float | None = None, from_rest: bool = False, video: bool = False,
                 camera: str = "cam_iso", progress: bool = True) -> dict:
    """One evaluation run with its outputs: ``track`` on a fresh ``pcc`` or ``twin`` plant,
    then ``write_outputs`` (table, time series, plots) and, on the twin with ``video``, an MP4
    of the run with the reference path drawn. ``params``: the MTJ parameters (default: those
    the baselines were tuned with). Returns the result, its metrics and the written files."""
    from pathlib import Path

    params = baseline_params() if params is None else params
    out = Path(out_dir)
    if plant_name not in ("pcc", "twin"):
        raise ValueError(f"plant must be 'pcc' or 'twin', got {plant_name!r}")
    recorder, on_step = None, None
    if plant_name == "pcc":
        plant = PCCPlant(robot, dt_s=params.dt_s)
    elif video:
        from ..sim.model import ModelOptions
        from ..sim.render import VideoRecorder
        from ..sim.twin import Twin

        plant = TwinPlant(Twin(robot, ModelOptions().for_period(params.dt_s), scene=True), dt_s=params.dt_s)
        path = trajectory.position(np.linspace(0, duration_s or trajectory.duration_s, 400))
        out.mkdir(parents=True, exist_ok=True)
        every = max(1, int(round(VIDEO_FRAME_S / params.dt_s)))  # a frame every ~50 ms, whatever the period
        recorder = VideoRecorder(plant.twin, out / "tracking.mp4", camera=camera, fps=1.0 / (every * params.dt_s))

        def on_step(k, ref, m):
            if k % every == 0:
                recorder.frame(reference=path, target=ref, caption=f"{label}, twin")
    else:
        plant = TwinPlant(robot, dt_s=params.dt_s)
    if progress:
        print(f"tracking {trajectory.name} with {label} on the {plant_name} plant ...", file=sys.stderr)
    try:
        res = track(build_controller(robot, params), tuner, plant, trajectory, duration_s=duration_s,
                    from_rest=from_rest, progress=progress, on_step=on_step)
    finally:
        if recorder is not None:
            recorder.close()
    files = write_outputs(res, out, title=f"{label} on the {plant_name} plant, {trajectory.name}")
    if recorder is not None:
        files["mp4"] = out / "tracking.mp4"
    return {"result": res, "metrics": res.metrics, "files": files}
