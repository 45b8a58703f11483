"""The rig's cascade as a model, free of I/O: how many inner periods an MTJ step spans, the
inner per-tendon tension PI a rig runs (its [inner] section), and the tendon lengths the
cascade computes from servo positions (the paper's section 2: pulley radius times servo angle),
corrected for the series compliance::

    L_i = L_straight,i - rho * winding_i + T_i / k

(L_straight: the tendon's length on the straight arm; winding: the servo angle from its
taut-straight position; T / k: the stretch of the spring, tendon and load cell.)
``hardware.cascade.Cascade`` runs them on the robot, ``cascade_plant.CascadePlant`` on the twin.
"""

from __future__ import annotations

import numpy as np

from tdcr_twin.control import TensionPI, TensionPIParams

from .config import RigConfig

__all__ = ["outer_every", "servo_tendon_lengths", "straight_tendon_lengths", "tension_pi"]


def outer_every(rig: RigConfig, period_s: float) -> int:
    """Inner periods per MTJ step for a controller of period ``period_s`` [s] on ``rig``: a
    whole number of the rig's inner periods (ValueError if it is not)."""
    n = period_s / rig.inner.period_s
    if not (np.isfinite(n) and round(n) >= 1 and abs(n - round(n)) < 1e-9):
        raise ValueError(f"the controller's period {period_s} s is not a whole number of the rig's inner period "
                         f"({rig.inner.period_s} s, {rig.source})")
    return int(round(n))


def tension_pi(rig: RigConfig, n_tendons: int) -> TensionPI:
    """The inner per-tendon tension PI of ``rig`` (its [inner] bandwidth, rate limit and
    period; its servos' angle limits), as the cascade and its plant model run it."""
    lo, hi = rig.servos.winding_range_rad()
    return TensionPI(n_tendons, TensionPIParams.from_stiffness(
        rig.inner.series_stiffness_n_m, rig.servos.pulley_radius_m, bandwidth_hz=rig.inner.bandwidth_hz,
        rate_limit_rad_s=rig.inner.rate_limit_rad_s, angle_min_rad=lo, angle_max_rad=hi, dt_s=rig.inner.period_s))


def servo_tendon_lengths(rig: RigConfig, straight_m, ticks, tensions_n) -> np.ndarray:
    """Tendon lengths (n,) [m] from servo positions [ticks] and tensions [N] (module docstring):
    ``straight_m`` (``straight_tendon_lengths``) less the winding, plus the spring's stretch."""
    T = np.maximum(np.asarray(tensions_n, float), 0.0)
    return (np.asarray(straight_m, float) - rig.servos.pulley_radius_m * rig.servos.winding_rad(ticks)
            + T / rig.inner.series_stiffness_n_m)


def straight_tendon_lengths(robot) -> np.ndarray:
    """(n_tendons,) tendon lengths on the straight arm [m]: from the base disk to the end disk
    of each tendon's segment."""
    ends = np.cumsum([s.length_m for s in robot.segments])
    return np.concatenate([np.full(len(s.tendon_angles_deg), ends[k]) for k, s in enumerate(robot.segments)])
