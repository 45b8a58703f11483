"""Kinematics and Jacobian validation from a run's log (paper section 5.3, Figure 12).

With harmonic tendon inputs (``python -m hardware.run --harmonic``) the robot's tendon
lengths L(t) (servo angles times pulley radius, stretch corrected) and the camera tip p(t)
are logged. Two checks of the constant-curvature model the controller relies on:

- forward kinematics: FK(L(t)) against p(t), RMSE per axis, raw and after removing the
  mean offset (a marker or camera-frame offset shifts every sample alike);
- the Jacobian: J(L) dL/dt against dp/dt, both derivatives from the same Savitzky-Golay
  filter (SciPy) over the camera samples, RMSE per axis.

    tdcr-twin validate-kinematics --log runs/hw/log.csv --robot long --out runs/kin

Works on any CSV with the columns ``t_s``, ``tip_{x,y,z}_m``, ``L1_m``..``Ln_m`` (and
optionally ``phase``, ``tip_valid`` and ``tip_age_s``), which is what ``hardware.log``
writes. With ``tip_age_s`` each camera sample is compared with the tendon lengths of the
moment its frames were taken (interpolated), not of the cycle that read it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hardware.log import camera_samples, group, missing, read_columns, stacked
from tdcr_twin.pcc.kinematics import Kinematics

__all__ = ["KinematicsValidation", "validate_kinematics", "from_log", "plot_validation"]


@dataclass
class KinematicsValidation:
    """Per camera sample: time (n,), camera tip (n, 3), FK tip (n, 3), camera velocity and
    J dL/dt (n, 3); the metrics [m, m/s]."""

    t_s: np.ndarray
    camera_m: np.ndarray
    fk_m: np.ndarray
    camera_velocity_m_s: np.ndarray
    jacobian_velocity_m_s: np.ndarray
    metrics: dict = field(default_factory=dict)


def _rmse(e):
    return {a: float(np.sqrt(np.mean(e[:, i] ** 2))) for i, a in enumerate("xyz")} | {
        "norm": float(np.sqrt(np.mean(np.sum(e**2, axis=1))))}


def validate_kinematics(robot, t_s, lengths_m, tip_m, *, window: int = 9) -> KinematicsValidation:
    """t_s (n,) [s], lengths_m (n, n_tendons) [m], tip_m (n, 3) [m] at the camera samples
    (in time order, roughly evenly spaced); window: Savitzky-Golay window in samples (odd)."""
    from scipy.signal import savgol_filter

    t = np.asarray(t_s, float)
    L = np.asarray(lengths_m, float)
    p = np.asarray(tip_m, float)
    n = len(t)
    if L.shape != (n, robot.n_tendons) or p.shape != (n, 3):
        raise ValueError(f"need t (n,), lengths (n, {robot.n_tendons}) and tip (n, 3); got {t.shape}, "
                         f"{L.shape}, {p.shape}")
    if not (np.all(np.isfinite(L)) and np.all(np.isfinite(p)) and np.all(np.isfinite(t))):
        raise ValueError("lengths, tips and times must be finite (drop invalid camera samples first)")
    if window % 2 == 0 or window < 5 or n < window:
        raise ValueError(f"window must be odd, >= 5 and at most the {n} samples, got {window}")
    dts = np.diff(t)
    if np.any(dts <= 0):
        raise ValueError("times must increase")
    dt = float(np.median(dts))
    kin = Kinematics(robot)
    fk = np.empty((n, 3))
    jv = np.empty((n, 3))
    Ldot = savgol_filter(L, window, 2, deriv=1, delta=dt, axis=0)
    for k in range(n):
        tip, J = kin.tip_and_jacobian(L[k])
        fk[k] = tip
        jv[k] = J @ Ldot[k]
    pdot = savgol_filter(p, window, 2, deriv=1, delta=dt, axis=0)
    e = fk - p
    offset = e.mean(axis=0)
    metrics = {
        "samples": n, "sample_period_s": dt,
        "fk_rmse_m": _rmse(e), "fk_rmse_offset_removed_m": _rmse(e - offset), "fk_mean_offset_m": offset.tolist(),
        "velocity_rmse_m_s": _rmse(jv - pdot),
        "camera_speed_rms_m_s": float(np.sqrt(np.mean(np.sum(pdot**2, axis=1)))),
    }
    return KinematicsValidation(t - t[0], p, fk, pdot, jv, metrics)


def from_log(robot, path: str | Path, *, phase: str | None = "harmonic", window: int = 9) -> KinematicsValidation:
    """Validation over a hardware log: the rows of ``phase`` (None: all) where the camera gave
    a new valid tip."""
    cols = read_columns(path)
    lacking = missing(cols, ["t_s", *group("tip"), *group("lengths", robot.n_tendons)])
    if lacking:
        raise ValueError(f"{path}: missing columns {lacking}")
    keep = np.ones(len(cols["t_s"]), bool)
    if phase is not None and "phase" in cols:
        keep &= np.array(cols["phase"]) == phase
    idx, t_cam = camera_samples(cols, keep)
    if idx.size == 0:
        raise ValueError(f"{path}: no rows with a valid camera tip" + (
            f" in phase {phase!r} (record with --harmonic, or pass --all-phases to use every row)" if phase else ""))
    tip = stacked(cols, "tip")
    L = stacked(cols, "lengths", robot.n_tendons)
    L_cam = np.column_stack([np.interp(t_cam, cols["t_s"], L[:, i]) for i in range(robot.n_tendons)])
    return validate_kinematics(robot, t_cam, L_cam, tip[idx], window=window)


def plot_validation(res: KinematicsValidation, path: str | Path, *, title: str = "") -> Path:
    """Figure 12: FK against camera (top), J dL/dt against camera velocity (bottom), per axis."""

    from tdcr_twin.plots import subplots

    m = res.metrics
    fig, ax = subplots(2, 3, figsize=(15, 7), constrained_layout=True)
    for i, a in enumerate("xyz"):
        ax[0, i].plot(res.t_s, res.camera_m[:, i] * 1e3, "k", lw=1, label="camera")
        ax[0, i].plot(res.t_s, res.fk_m[:, i] * 1e3, "--", lw=1.2, label="forward kinematics")
        ax[0, i].set_title(f"{a}: RMSE {m['fk_rmse_m'][a] * 1e3:.2f} mm "
                           f"({m['fk_rmse_offset_removed_m'][a] * 1e3:.2f} without the mean offset)")
        ax[0, i].set_ylabel(f"{a} [mm]")
        ax[1, i].plot(res.t_s, res.camera_velocity_m_s[:, i] * 1e3, "k", lw=1, label="camera (differentiated)")
        ax[1, i].plot(res.t_s, res.jacobian_velocity_m_s[:, i] * 1e3, "--", lw=1.2, label="J dL/dt")
        ax[1, i].set_title(f"d{a}/dt: RMSE {m['velocity_rmse_m_s'][a] * 1e3:.2f} mm/s")
        ax[1, i].set_ylabel(f"d{a}/dt [mm/s]")
        for r in (0, 1):
            ax[r, i].set_xlabel("t [s]")
            ax[r, i].grid(alpha=0.3)
    ax[0, 0].legend()
    ax[1, 0].legend()
    fig.suptitle(title or "kinematics (A) and Jacobian (B) against the camera")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    return path
