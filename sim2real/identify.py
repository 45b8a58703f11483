"""System identification of the twin from a hardware log (issue 7, deliverable 2).

A log of ``python -m hardware.run`` holds, every cycle, the servo goals and positions (ticks)
and the camera tip. The logged goals, held for one cycle each, go through a model of the
AX-12A position loop (``ServoDrive.shaft_ticks``: the shaft moves towards its goal at the
servo's speed and only once the goal is more than the compliance margin away; then, when
fitted, a pulley dead band), and the shaft angles drive the twin in position mode (series
springs: rest length = L_straight - rho * winding - offset, ``Twin.use_series_actuators``).
SciPy's ``least_squares`` adjusts the twin's uncertain parameters until the predicted tip
meets the camera:

    bending-stiffness scale, joint-damping scale (both on a log scale), tendon friction [N],
    per-tendon length offsets [m] (pretension / zero-position errors), camera-frame offset [m],
    camera delay [s] (the latency from a goal to the frame that shows its effect, beyond the
    logged frame age: command transport plus exposure to arrival), pulley backlash [rad]

A pure delay and the twin's damping both make the tip lag; on one slow harmonic they are
the same to first order (phase omega tau) and trade off. Steps of the bend
(``python -m hardware.run --steps``) separate them: damping sets the overshoot and the
ringing of each step response, a delay only shifts it. A recording for the fit:

    python -m hardware.run ... --harmonic 5,4,2 --steps 4,0.8,20

On the emulator run both at ``--time-scale 4``: the virtual cameras' latency is wall-clock
time (rendering, streaming), so its jitter in robot seconds shrinks with the time scale; at
2 on a loaded machine it varied by tens of milliseconds and biased the damping.

The log is split in time: the first ``train_fraction`` fits, the rest is held out; the tip
RMSE on the held-out part is reported for the nominal and the fitted twin.

    tdcr-twin identify --log runs/hw/log.csv --robot long --out runs/id

writes ``identified.json`` (values, RMSE, command), ``robot.toml`` (the description with the
fitted Young's modulus: the twin and the environment load it; named ``ARM_identified``, for
which ``tdcr-twin track`` and ``hardware.run`` take ``ARM``'s tuned baselines), ``emulator.toml`` (the
fitted damping and friction in the emulator's format) and ``identify.png``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from tdcr_twin.rig.ax12a import TICKS_PER_RAD, moving_speed_rad_s, position_loop_move
from tdcr_twin.rig.config import RigConfig, RigConfigError, read_toml, winding_rad
from hardware.log import camera_samples, group, missing, read_columns, stacked
from tdcr_twin.control.baselines import IDENTIFIED_SUFFIX
from tdcr_twin.validation.replay import play

__all__ = ["PARAMETERS", "ServoDrive", "Identification", "LogReplay", "identify"]

PARAMETERS = ["stiffness_scale", "damping_scale", "tendon_friction_n"] + [f"offset_L{i}_m" for i in range(1, 7)] + [
    "camera_dx_m", "camera_dy_m", "camera_dz_m", "camera_delay_s", "backlash_rad"]


@dataclass(frozen=True)
class ServoDrive:
    """How servo goals become shaft angles and rest lengths (the rig file's [servos] and
    [inner] values).

    compliance_margin_ticks: the servo holds still while its goal is within this many ticks
    (0: an ideal servo); speed_rad_s: its largest shaft speed (inf: an ideal servo)."""

    pulley_radius_m: float
    zero_ticks: tuple[int, ...]
    direction: int
    series_stiffness_n_m: float
    compliance_margin_ticks: int = 0
    speed_rad_s: float = float("inf")

    def __post_init__(self):
        if not (self.compliance_margin_ticks >= 0 and self.speed_rad_s > 0):
            raise ValueError(f"compliance_margin_ticks must be >= 0 and speed_rad_s > 0, got "
                             f"{self.compliance_margin_ticks!r}, {self.speed_rad_s!r}")

    @classmethod
    def from_rig_toml(cls, path: str | Path) -> "ServoDrive":
        """The drive of a rig file, read as ``hardware.run`` reads it (``RigConfig``); the
        values the replay rests on must be written in the file, not taken by default."""
        raw = read_toml(path, "rig file", RigConfigError)
        lacking = [f"[{sec}] {key}" for sec, key in (("servos", "pulley_radius_m"), ("servos", "zero_ticks"),
                                                     ("inner", "series_stiffness_n_m"))
                   if key not in raw.get(sec, {})]
        if lacking:
            raise ValueError(f"{path}: the rig file has no {', '.join(lacking)}")
        rig = RigConfig.from_dict(raw, source=str(path))
        s = rig.servos
        return cls(s.pulley_radius_m, tuple(s.zero_ticks), s.direction, rig.inner.series_stiffness_n_m,
                   s.compliance_margin, moving_speed_rad_s(s.moving_speed))

    def winding_rad(self, ticks) -> np.ndarray:
        return winding_rad(ticks, self.zero_ticks, self.direction)

    def shaft_ticks(self, t_goal_s, goals, times_s) -> np.ndarray:
        """The shaft angles [ticks] (n, 6) at the starts ``times_s`` (n,) of the physics steps,
        for goals (m, 6) [ticks] sent at ``t_goal_s`` (m,) and held until the next one. Per
        step of length dt, from the first goal (the AX-12A position loop)::

            e = goal - shaft;  shaft += clip(e, -v dt, v dt)  if |e| > margin  else 0

        (``tdcr_twin.rig.ax12a.position_loop_move``, the emulator's servo model too).
        """
        t_goal_s, goals, times_s = np.asarray(t_goal_s, float), np.asarray(goals, float), np.asarray(times_s, float)
        k = np.clip(np.searchsorted(t_goal_s, times_s, side="right") - 1, 0, len(t_goal_s) - 1)
        held = goals[k]
        if self.compliance_margin_ticks == 0 and not np.isfinite(self.speed_rad_s):
            return held
        dt = np.diff(times_s, prepend=times_s[0])
        out = np.empty_like(held)
        shaft = held[0].copy()
        margin = float(self.compliance_margin_ticks)
        for j in range(len(times_s)):
            e = held[j] - shaft
            step = self.speed_rad_s * TICKS_PER_RAD * dt[j]
            shaft = shaft + position_loop_move(e, margin, step)
            out[j] = shaft
        return out


class LogReplay:
    """The servo goals of a log replayed into a twin; ``tips(theta)`` -> the predicted
    camera tips (n, 3) at the log's camera samples for the parameter vector (PARAMETERS
    order, with the first two as natural logarithms).

    The shaft angles are computed once (``ServoDrive.shaft_ticks``) on the physics grid,
    which runs ``max_lead_s`` past the last camera sample so that a camera delay down to
    ``-max_lead_s`` stays inside it."""

    def __init__(self, robot, drive: ServoDrive, log_path: str | Path, *, timestep_s: float = 0.005,
                 phases=("harmonic", "steps", "track", "preroll", "pretension"), max_lead_s: float = 0.1):
        from tdcr_twin.sim.model import ModelOptions
        from tdcr_twin.sim.twin import Twin

        cols = read_columns(log_path)
        lacking = missing(cols, ["t_s", *group("tip"), "tip_valid", *group("positions")])
        if lacking:
            raise ValueError(f"{log_path}: not a hardware log (missing {lacking})")
        t = cols["t_s"]
        logged = np.array(cols.get("phase", ["harmonic"] * len(t)))
        keep = np.isin(logged, phases)
        self.t_log = t[keep]
        self.phases = sorted(set(logged[keep].tolist()))  # the phases replayed
        idx, self.t_cam = camera_samples(cols, keep)
        self.tip = stacked(cols, "tip")[idx]
        if self.tip.shape[0] < 10:
            raise ValueError(f"{log_path}: only {self.tip.shape[0]} valid camera samples")
        self.robot, self.drive = robot, drive
        self.twin = Twin(robot, ModelOptions(timestep_s=timestep_s))
        self.twin.use_series_actuators(drive.series_stiffness_n_m, 0.02 * drive.series_stiffness_n_m * timestep_s)
        self.straight = self.twin.tendon_lengths()
        dt = self.twin.timestep_s
        n = int(np.ceil((self.t_cam[-1] + max_lead_s - self.t_log[0]) / dt)) + 2
        self.times = self.t_log[0] + dt * np.arange(1, n + 1)  # the ends of the physics steps
        if not missing(cols, group("goals")):
            # the goals go out every cycle: a finer input than the positions, which are read
            # on outer cycles only; the servo model turns them into shaft angles
            goals = stacked(cols, "goals")[keep]
            self.shaft = drive.shaft_ticks(self.t_log, goals, self.times - dt)
        else:
            pos = stacked(cols, "positions")[keep]
            new = np.concatenate([[True], np.any(np.diff(pos, axis=0) != 0, axis=1)])  # the reads
            self.shaft = np.column_stack([np.interp(self.times - dt, self.t_log[new], pos[new, i]) for i in range(6)])
        self.evaluations = 0

    def tips(self, theta) -> np.ndarray:
        theta = np.asarray(theta, float)
        tw, d = self.twin, self.drive
        tw.reset()
        tw.set_parameters(stiffness_scale=float(np.exp(theta[0])), damping_scale=float(np.exp(theta[1])),
                          tendon_friction_n=float(abs(theta[2])))
        offsets, cam, delay = theta[3:9], theta[9:12], float(theta[12])
        ticks = play(self.shaft, abs(float(theta[13])) * TICKS_PER_RAD, initial=self.shaft[0])
        rest = np.maximum(self.straight - d.pulley_radius_m * d.winding_rad(ticks) - offsets, 1e-3)
        path = np.empty((len(self.times), 3))
        for j in range(len(self.times)):
            tw.set_rest_lengths(rest[j])
            tw.step(1)
            path[j] = tw.tip_position()
        # tips at the camera times, interpolated between physics steps (smooth in the delay)
        t_cam = self.t_cam - delay
        out = np.column_stack([np.interp(t_cam, self.times, path[:, i]) for i in range(3)]) + cam
        self.evaluations += 1
        return out


@dataclass
class Identification:
    nominal: np.ndarray
    fitted: np.ndarray
    rmse_m: dict  # {"nominal"|"fitted": {"train": ..., "held_out": ...}}
    evaluations: int
    names: list
    train_fraction: float = 0.7
    tips: dict = field(default_factory=dict)  # {"nominal"|"fitted": (n, 3)} predicted camera tips [m]

    def values(self, theta=None) -> dict:
        theta = self.fitted if theta is None else theta
        v = dict(zip(self.names, np.asarray(theta, float).tolist(), strict=True))
        v["stiffness_scale"], v["damping_scale"] = float(np.exp(theta[0])), float(np.exp(theta[1]))
        v["tendon_friction_n"] = float(abs(theta[2]))
        v["backlash_rad"] = float(abs(theta[13]))
        return v


def identify(replay: LogReplay, *, fit=("stiffness_scale", "damping_scale", "tendon_friction_n", "camera_delay_s"),
             train_fraction: float = 0.7, max_nfev: int = 60, progress_every: int = 0) -> Identification:
    """Fit the parameters named in ``fit`` (others stay nominal) on the first
    ``train_fraction`` of the camera samples; RMSE of the tip-error norm on both parts.

    ``progress_every`` > 0: a line on stderr after every that many replays of the fit (the
    least-squares evaluations and the finite-difference Jacobian's; each replays the whole
    training part, about 1.6 s for the report's 28 s recording on one core): replays so far,
    the best training tip RMSE [mm] and the seconds elapsed."""
    import sys
    import time

    from scipy.optimize import least_squares

    if isinstance(progress_every, bool) or not isinstance(progress_every, int) or progress_every < 0:
        raise ValueError(f"progress_every must be an integer >= 0 (0: no progress lines), got {progress_every!r}")

    unknown = [f for f in fit if f not in PARAMETERS]
    if unknown:
        raise ValueError(f"unknown parameter(s) {unknown}; choose from {PARAMETERS}")
    if not 0.1 <= train_fraction <= 0.95:
        raise ValueError(f"train_fraction must be in [0.1, 0.95], got {train_fraction}")
    nominal = np.zeros(len(PARAMETERS))
    free = [PARAMETERS.index(f) for f in fit]
    n = len(replay.t_cam)
    split = int(round(train_fraction * n))

    def full(x):
        theta = nominal.copy()
        theta[free] = x
        return theta

    t0, done, best = time.monotonic(), [0], [np.inf]

    def residuals(x):
        r = replay.tips(full(x))[:split] - replay.tip[:split]
        done[0] += 1
        best[0] = min(best[0], float(np.sqrt(np.mean(np.sum(r**2, axis=1)))))
        if progress_every and done[0] % progress_every == 0:
            print(f"identify: {done[0]} replays, best training tip RMSE {best[0] * 1e3:.2f} mm, "
                  f"{time.monotonic() - t0:.0f} s", file=sys.stderr, flush=True)
        return r.ravel()

    scale = np.array([{0: 0.1, 1: 0.1, 2: 0.2, 12: 0.02, 13: 0.002}.get(i, 1e-3) for i in free])
    res = least_squares(residuals, nominal[free], x_scale=scale, diff_step=1e-2, max_nfev=max_nfev, method="trf")
    fitted = full(res.x)

    tips = {"nominal": replay.tips(nominal), "fitted": replay.tips(fitted)}

    def rmse(pred):
        e = np.linalg.norm(pred - replay.tip, axis=1)
        return {"train": float(np.sqrt(np.mean(e[:split] ** 2))), "held_out": float(np.sqrt(np.mean(e[split:] ** 2)))}

    return Identification(nominal, fitted, {k: rmse(v) for k, v in tips.items()}, replay.evaluations,
                          list(PARAMETERS), train_fraction, tips)


def identified_name(name: str) -> str:
    """The name of the robot identified from robot ``name``: ``NAME_identified``, which the
    baselines lookup (``tdcr_twin.control.baselines.baseline_arm``) reads as "NAME's tuned
    baselines apply"; an identified robot identified again keeps its name."""
    return name if name.endswith(IDENTIFIED_SUFFIX) else name + IDENTIFIED_SUFFIX


def identified_notes(robot, stiffness_scale: float) -> str:
    """The identified robot's ``notes``: where it came from, which baselines it runs with."""
    arm = robot.name.removesuffix(IDENTIFIED_SUFFIX) or robot.name
    return (f"Identified from robot {robot.name!r} by tdcr-twin identify (Young's modulus x{stiffness_scale:.4g}); "
            f"named {identified_name(robot.name)!r}, so the controllers take the {arm!r} arm's tuned baselines "
            f"(the default arm's if it has none). {robot.name}: {robot.notes}").strip()


def write_outputs(ident: Identification, replay: LogReplay, out: str | Path, *, command: str = "") -> dict:
    """identified.json, robot.toml (Young's modulus scaled), emulator.toml, identify.png."""
    import json


    from tdcr_twin.plots import subplots

    from tdcr_twin.robot import save_toml

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    v = ident.values()
    robot = replay.robot
    fitted_robot = replace(robot, name=identified_name(robot.name), notes=identified_notes(robot, v["stiffness_scale"]),
                           backbone=replace(robot.backbone,
                                            youngs_modulus_pa=robot.backbone.youngs_modulus_pa * v["stiffness_scale"]))
    save_toml(fitted_robot, out / "robot.toml")
    (out / "emulator.toml").write_text(
        "# identified by tdcr-twin identify: the emulator's robot made like the logged one\n"
        f"damping_scale = {v['damping_scale']:.6g}\nstiffness_scale = {v['stiffness_scale']:.6g}\n"
        f"tendon_friction_n = {v['tendon_friction_n']:.6g}\n", encoding="utf-8")
    summary = {"values": v, "rmse_m": ident.rmse_m, "evaluations": ident.evaluations, "command": command,
               "samples": int(len(replay.t_cam)), "train_fraction": ident.train_fraction}
    (out / "identified.json").write_text(json.dumps(summary, indent=2))
    nominal, fitted = (ident.tips[k] if k in ident.tips else replay.tips(getattr(ident, k))
                       for k in ("nominal", "fitted"))
    fig, ax = subplots(1, 3, figsize=(15, 4), constrained_layout=True)
    for i, a in enumerate("xyz"):
        ax[i].plot(replay.t_cam, replay.tip[:, i] * 1e3, "k", lw=1, label="camera")
        ax[i].plot(replay.t_cam, nominal[:, i] * 1e3, ":", lw=1.2, label="nominal twin")
        ax[i].plot(replay.t_cam, fitted[:, i] * 1e3, "--", lw=1.2, label="identified twin")
        ax[i].set_xlabel("t [s]")
        ax[i].set_ylabel(f"{a} [mm]")
        ax[i].grid(alpha=0.3)
    split = replay.t_cam[min(int(round(ident.train_fraction * len(replay.t_cam))), len(replay.t_cam) - 1)]
    for a in ax:
        a.axvline(split, color="grey", lw=0.8)
    ax[0].legend()
    r = ident.rmse_m
    fig.suptitle(f"held-out tip RMSE {r['nominal']['held_out'] * 1e3:.2f} mm nominal -> "
                 f"{r['fitted']['held_out'] * 1e3:.2f} mm identified")
    fig.savefig(out / "identify.png", dpi=100)
    return summary
