"""The cascade controller of the paper's Figure 11, free of any I/O: the outer MTJ loop (with
its gain tuner) turns the tip error into desired tensions, the inner per-tendon PI turns the
tension error into servo goal positions. ``hardware.run`` feeds it the rig's measurements;
tests and benches can feed it anything that measures the same quantities. Tendon lengths
for the Jacobian come from the servos (``tdcr_twin.rig.cascade.servo_tendon_lengths``).
"""

from __future__ import annotations

import numpy as np

from tdcr_twin.control import MTJParams, OnlineJacobianParams, build_controller
from tdcr_twin.control.tuners import agent_state
from tdcr_twin.rig.cascade import outer_every, servo_tendon_lengths, straight_tendon_lengths, tension_pi
from tdcr_twin.rig.config import RigConfig

from .safety import SafetyMonitor

__all__ = ["Cascade"]


class Cascade:
    """Outer MTJ (or the online-Jacobian peer) + inner tension PI + safety clamps for one robot on one rig.

    tuner: a gain tuner (fixed, fuzzy or the DRL actor; ``tdcr_twin.control.baselines``).
    params: the outer controller's parameters (MTJParams, or OnlineJacobianParams for the
    peer: ``control.build_controller``); their period is the outer loop's, a whole number of
    the rig's inner periods (``outer_every``).
    """

    def __init__(self, robot, rig: RigConfig, tuner, params: MTJParams | OnlineJacobianParams,
                 safety: SafetyMonitor | None = None):
        self.outer_every = outer_every(rig, params.dt_s)
        self.robot, self.rig, self.tuner = robot, rig, tuner
        self.n = robot.n_tendons
        if self.n != len(rig.servos.ids):
            raise ValueError(f"robot {robot.name!r} has {self.n} tendons, the rig {len(rig.servos.ids)} servos")
        self.mtj = build_controller(robot, params)
        self.pi = tension_pi(rig, self.n)
        self.safety = safety if safety is not None else SafetyMonitor(rig.safety, self.n)
        self.straight_m = straight_tendon_lengths(robot)
        self.desired_n = np.full(self.n, rig.safety.min_pretension_n)
        self.gains = None

    def reset(self, ticks) -> None:
        """Start both loops at the servos' present positions (bumpless)."""
        self.mtj.reset()
        self.tuner.reset()
        self.pi.reset(self.rig.servos.winding_rad(ticks))
        self.desired_n = np.full(self.n, self.rig.safety.min_pretension_n)

    def tendon_lengths(self, ticks, tensions_n) -> np.ndarray:
        """Servo-derived tendon lengths (n,) [m] (module docstring)."""
        return servo_tendon_lengths(self.rig, self.straight_m, ticks, tensions_n)

    def outer(self, t_s: float, tip_m, ticks, tensions_n, reference_m, reference_velocity_m_s, *,
              tip_age_s: float = 0.0) -> np.ndarray:
        """One MTJ step: desired tensions (n,) [N], clamped by the safety layer. ``tip_age_s``:
        the camera tip's age [s], for a law that predicts the tip (``MTJParams.predict_tip``)."""
        tip = np.asarray(tip_m, float)
        e = np.asarray(reference_m, float) - tip
        state = agent_state(tip, e, tensions_n)
        edot = np.asarray(reference_velocity_m_s, float) - self.mtj.velocity
        self.gains = self.tuner.gains(state, edot)
        T = self.mtj.step(tip, self.tendon_lengths(ticks, tensions_n), reference_m, reference_velocity_m_s, self.gains,
                          tip_age_s if np.isfinite(tip_age_s) else 0.0)
        self.desired_n = self.safety.desired(T, t_s)
        return self.desired_n.copy()

    def hold(self, t_s: float, tensions_n) -> np.ndarray:
        """Set desired tensions directly (the pretension phase), clamped like the MTJ's."""
        self.desired_n = self.safety.desired(np.asarray(tensions_n, float), t_s)
        return self.desired_n.copy()

    def inner(self, measured_n, dt_s: float | None = None, t_s: float = 0.0) -> np.ndarray:
        """One PI step on the latest load-cell tensions (``dt_s`` since the last, from the
        board's clock): servo goal positions (n,) [ticks]. Trips if a tendon's loop has sat at
        its angle limit, far from its target, for too long."""
        goals = self.rig.servos.ticks(self.pi.step(self.desired_n, measured_n, dt_s))
        self.safety.check_tension_loop(self.pi.at_limit, self.desired_n - np.asarray(measured_n, float), t_s)
        return goals
