"""The inner loop of the cascade (paper Figure 11): per tendon, a PI controller from the
tension error to the servo's winding angle.

The outer MTJ loop sets desired tensions T_d; the servos are position-controlled, so each
tendon gets (every inner period dt, at the load-cell rate)::

    e       = T_d - T                                  tension error [N]
    theta_I = theta_I + K_I e dt                       integral, clamped to the angle range
    theta_c = clip(theta_I + K_P e, theta_min, theta_max)
    theta   = theta_prev + clip(theta_c - theta_prev, -r dt, r dt)   angle-rate limit r

with theta the winding angle [rad] (a larger angle winds more tendon onto the pulley and pulls
harder). Anti-windup: the integral stops at the angle range and does not integrate further in
the direction of a saturated or rate-limited output. Through a pulley of radius rho and a
tendon of series stiffness k, the plant is dT/dtheta = k rho [N/rad], so ``from_stiffness``
places the loop's corner at a chosen bandwidth: K_I = 2 pi f / (k rho), K_P = K_I / (2 pi f) / 2.
NumPy only, like the rest of ``tdcr_twin.control``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["TensionPI", "TensionPIParams"]


@dataclass(frozen=True)
class TensionPIParams:
    """Gains and limits of the per-tendon tension PI (same for every tendon).

    kp_rad_per_n: proportional gain [rad/N]; ki_rad_per_n_s: integral gain [rad/(N s)];
    rate_limit_rad_s: largest winding-angle change per second [rad/s];
    angle_min_rad, angle_max_rad: winding-angle range (from the servo's angle limits) [rad];
    dt_s: inner period [s].
    """

    kp_rad_per_n: float
    ki_rad_per_n_s: float
    rate_limit_rad_s: float
    angle_min_rad: float
    angle_max_rad: float
    dt_s: float

    def __post_init__(self):
        for name in ("kp_rad_per_n", "ki_rad_per_n_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        for name in ("rate_limit_rad_s", "dt_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if not (np.isfinite(self.angle_min_rad) and np.isfinite(self.angle_max_rad)
                and self.angle_min_rad < self.angle_max_rad):
            raise ValueError(f"angle range must be finite with min < max, got "
                             f"[{self.angle_min_rad!r}, {self.angle_max_rad!r}]")

    @classmethod
    def from_stiffness(cls, stiffness_n_m: float, pulley_radius_m: float, *, bandwidth_hz: float,
                       rate_limit_rad_s: float, angle_min_rad: float, angle_max_rad: float,
                       dt_s: float) -> "TensionPIParams":
        """Gains for a loop of bandwidth ``bandwidth_hz`` on a tendon of series stiffness
        ``stiffness_n_m`` wound on a pulley of radius ``pulley_radius_m``."""
        if not (stiffness_n_m > 0 and pulley_radius_m > 0 and bandwidth_hz > 0):
            raise ValueError("stiffness, pulley radius and bandwidth must be > 0")
        plant = stiffness_n_m * pulley_radius_m  # dT/dtheta [N/rad]
        w = 2 * np.pi * bandwidth_hz
        return cls(kp_rad_per_n=0.5 / plant, ki_rad_per_n_s=w / plant, rate_limit_rad_s=rate_limit_rad_s,
                   angle_min_rad=angle_min_rad, angle_max_rad=angle_max_rad, dt_s=dt_s)


class TensionPI:
    """Per-tendon tension PI (module docstring). ``reset(angles)`` starts it bumplessly at the
    servos' present winding angles; ``step`` returns the next commanded angles (n,) [rad]."""

    def __init__(self, n_tendons: int, params: TensionPIParams):
        if not (isinstance(n_tendons, int) and n_tendons >= 1):
            raise ValueError(f"n_tendons must be an integer >= 1, got {n_tendons!r}")
        if not isinstance(params, TensionPIParams):
            raise TypeError("TensionPI needs TensionPIParams")
        self.n = n_tendons
        self.params = params
        self.integral = np.zeros(n_tendons)
        self.angle = np.zeros(n_tendons)

    @property
    def at_limit(self) -> np.ndarray:
        """(n,) bool: outputs at the angle range's ends."""
        return (self.angle <= self.params.angle_min_rad) | (self.angle >= self.params.angle_max_rad)

    def reset(self, angles_rad) -> None:
        a = self._vec("angles_rad", angles_rad)
        p = self.params
        self.angle = np.clip(a, p.angle_min_rad, p.angle_max_rad)
        self.integral = self.angle.copy()

    def _vec(self, name, v) -> np.ndarray:
        v = np.asarray(v, dtype=float)
        if v.shape != (self.n,) or not np.all(np.isfinite(v)):
            raise ValueError(f"{name} must be {self.n} finite numbers, got {v!r}")
        return v

    def step(self, desired_n, measured_n, dt_s: float | None = None) -> np.ndarray:
        """desired_n, measured_n: (n,) [N] -> commanded winding angles (n,) [rad].

        dt_s: the time since the last step as the measurements' timestamps give it (default
        the nominal period); clipped to 0.5-3 periods so that a clock glitch cannot make a
        large step."""
        p = self.params
        dt = p.dt_s if dt_s is None else float(np.clip(dt_s, 0.5 * p.dt_s, 3.0 * p.dt_s))
        e = self._vec("desired_n", desired_n) - self._vec("measured_n", measured_n)
        trial = np.clip(self.integral + p.ki_rad_per_n_s * e * dt, p.angle_min_rad, p.angle_max_rad)
        command = np.clip(trial + p.kp_rad_per_n * e, p.angle_min_rad, p.angle_max_rad)
        step = p.rate_limit_rad_s * dt
        out = self.angle + np.clip(command - self.angle, -step, step)
        # Anti-windup (conditional integration): no new integral where the output is held by
        # the rate limit or the angle range in the direction the error pushes.
        rate_held = (np.abs(command - self.angle) > step) & (np.sign(command - self.angle) == np.sign(e))
        range_held = ((command >= p.angle_max_rad) & (e > 0)) | ((command <= p.angle_min_rad) & (e < 0))
        self.integral = np.where(rate_held | range_held, self.integral, trial)
        self.angle = out
        return out.copy()
