"""The twin driven the way ``hardware.run`` drives the robot, as a plant of
``tdcr_twin.tasks.plants`` (``reset()``, ``apply(tensions)`` -> ``Measurement``): the MTJ's
tensions are desired tensions for the inner loop, not forces on the arm.

Per control period ``dt_s`` (a whole number of the rig's inner periods, ``cascade.outer_every``;
10 ms each with configs/rig.toml), once every inner period:

1. the tension PI of the rig (``cascade.tension_pi``: its bandwidth, rate limit and angle
   range) turns the desired tensions (clamped to [min_pretension_n, soft_limit_n], as the
   safety layer clamps them) and the load cells' tensions into winding angles, which become
   goal positions in whole servo ticks within the angle limits;
2. for every physics step of the inner period, the AX-12A position loop moves each shaft
   towards its goal at the servo's speed (the moving-speed register; 0 = 114 rpm) unless the
   goal is within the compliance margin (``ax12a.position_loop_move``), and stops
   winding against more than the stall torque (1.5 N m); the pulley follows with a dead band
   (``backlash_rad``); it winds the tendon's series spring (``Twin.use_series_actuators``),
   so the tension follows from the servo's angle and the arm's motion.

The measurement is what the cascade sees: the camera's tip (``camera``, as the other plants),
the servo-derived tendon lengths (``cascade.servo_tendon_lengths``, as the cascade computes them: straight length minus pulley
radius times the winding of the ticks, plus the spring's stretch) and the load cells'
tensions (with ``loadcell_noise_n`` of noise). The emulator's body
(``hardware.emulator.physics.RobotBody``) is the same model behind a serial bus;
tests/tdcr_twin/rig/test_cascade_plant.py holds the two against each other.

``variant_plant`` builds the plant a ``tasks.plants.PlantVariant`` is, through the cascade where
the variant says so (``PlantVariant.cascade``): the robustness bench and the tuning family use it.
"""

from __future__ import annotations

import numpy as np

from tdcr_twin.tasks.camera import Camera, CameraModel
from tdcr_twin.tasks.plants import Measurement

from .ax12a import STALL_TORQUE_NM, TICKS_PER_RAD, moving_speed_rad_s, position_loop_move
from .cascade import outer_every, servo_tendon_lengths, straight_tendon_lengths, tension_pi
from .config import RigConfig

__all__ = ["CascadePlant", "variant_plant"]

TIMESTEP_S = 0.005  # the physics timestep of a twin built here: the emulator's (configs/emulator.toml)


class CascadePlant:
    """The twin behind the rig's inner tension loop and servos (module docstring).

    robot_or_twin: a robot (a twin is built for it with the emulator's 5 ms timestep) or a
    ``sim.twin.Twin`` whose physical parameters are kept, its timestep dividing the rig's inner
    period; rig: the rig (default configs/rig.toml); its robot must have as many tendons as
    it has servos; dt_s: the control period [s], the controller's."""

    def __init__(self, robot_or_twin, rig: RigConfig | None = None, *, dt_s: float = 0.05, camera: CameraModel | None = None,
                 rng: np.random.Generator | None = None, tip_payload_kg: float = 0.0, backlash_rad: float = 0.0,
                 loadcell_noise_n: float = 0.0):
        from tdcr_twin.sim.model import ModelOptions
        from tdcr_twin.sim.twin import Twin

        self.rig = RigConfig.load() if rig is None else rig
        self.twin = robot_or_twin if isinstance(robot_or_twin, Twin) else \
            Twin(robot_or_twin, ModelOptions(timestep_s=TIMESTEP_S))
        self.robot = self.twin.robot
        self.n = self.robot.n_tendons
        if self.n != len(self.rig.servos.ids):
            raise ValueError(f"robot {self.robot.name!r} has {self.n} tendons, the rig {len(self.rig.servos.ids)} servos")
        if not (np.isfinite(backlash_rad) and backlash_rad >= 0 and np.isfinite(loadcell_noise_n)
                and loadcell_noise_n >= 0):
            raise ValueError(f"backlash_rad and loadcell_noise_n must be finite and >= 0, got {backlash_rad!r}, "
                             f"{loadcell_noise_n!r}")
        inner = self.rig.inner
        steps = inner.period_s / self.twin.timestep_s
        if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
            raise ValueError(f"the rig's inner period ({inner.period_s} s) must be a multiple of the twin's timestep "
                             f"({self.twin.timestep_s} s)")
        self.physics_steps = int(round(steps))
        self.outer_every = outer_every(self.rig, dt_s)
        self.dt_s = float(dt_s)
        self.k = inner.series_stiffness_n_m
        if not self.twin.series:
            self.twin.use_series_actuators(self.k, damping_n_s_m=0.02 * self.k * self.twin.timestep_s)
        self.r = self.rig.servos.pulley_radius_m
        self.zero_rad = np.asarray(self.rig.servos.zero_ticks, float) / TICKS_PER_RAD
        self.speed_rad_s = float(moving_speed_rad_s(self.rig.servos.moving_speed))
        self.margin_rad = self.rig.servos.compliance_margin / TICKS_PER_RAD
        self.stall_n = STALL_TORQUE_NM * self.rig.servos.torque_limit / 1023.0 / self.r
        self.backlash_rad, self.loadcell_noise_n = float(backlash_rad), float(loadcell_noise_n)
        self.pi = tension_pi(self.rig, self.n)
        self.measured_straight_m = straight_tendon_lengths(self.robot)  # what the cascade takes as straight
        self.camera = Camera(camera, rng)
        self.rng = np.random.default_rng() if rng is None else rng
        self.twin.set_payload(tip_payload_kg)
        self.tip_payload_kg = self.twin.payload_kg
        self.reset()

    def reset(self) -> Measurement:
        """The straight arm, every pulley at its taut-straight position (no tension)."""
        self.twin.reset()
        self.camera.reset()
        self.straight_m = self.twin.tendon_lengths()
        self.shaft = self.zero_rad.copy()
        self.pulley = self.shaft.copy()
        self._wind()
        self.tension = self.twin.tendon_tensions()
        self.pi.reset(self.winding_rad(self.ticks))
        return self._measure()

    @property
    def ticks(self) -> np.ndarray:
        """The servos' present positions [ticks] (their 0.29 degree resolution)."""
        return np.round(self.shaft * TICKS_PER_RAD).astype(int)

    def winding_rad(self, ticks) -> np.ndarray:
        return self.rig.servos.winding_rad(ticks)

    def _wind(self) -> None:
        s = self.rig.servos
        winding = s.direction * (self.pulley - self.zero_rad)
        self.twin.set_rest_lengths(np.maximum(self.straight_m - self.r * winding, 1e-3))

    def apply(self, tensions_n) -> Measurement:
        """One outer period with ``tensions_n`` (n,) [N] as the desired tensions."""
        T = np.asarray(tensions_n, dtype=float)
        if T.shape != (self.n,) or not np.all(np.isfinite(T)):
            raise ValueError(f"tensions must be {self.n} finite values, got {tensions_n!r}")
        safety, s = self.rig.safety, self.rig.servos
        desired = np.clip(T, safety.min_pretension_n, safety.soft_limit_n)
        dt = self.twin.timestep_s
        for _ in range(self.outer_every):
            goal = s.ticks(self.pi.step(desired, self.load_cells(), self.rig.inner.period_s)) / TICKS_PER_RAD
            for _ in range(self.physics_steps):
                move = position_loop_move(goal - self.shaft, self.margin_rad, self.speed_rad_s * dt)
                stalled = self.tension >= self.stall_n
                move = np.where(stalled & (np.sign(move) == s.direction), 0.0, move)
                self.shaft = self.shaft + move
                self.pulley = np.clip(self.pulley, self.shaft - self.backlash_rad / 2, self.shaft + self.backlash_rad / 2)
                self._wind()
                self.twin.step(1)
                self.tension = self.twin.tendon_tensions()
        return self._measure()

    def load_cells(self) -> np.ndarray:
        if self.loadcell_noise_n == 0:
            return self.tension.copy()
        return self.tension + self.loadcell_noise_n * self.rng.standard_normal(self.n)

    def _measure(self) -> Measurement:
        t = self.twin
        self.camera.record(t.time_s, t.tip_position())
        tip, age = self.camera.see(t.time_s)
        cells = self.load_cells()
        return Measurement(t.time_s, tip, servo_tendon_lengths(self.rig, self.measured_straight_m, self.ticks, cells),
                           cells, age)

    @property
    def true_tip_m(self) -> np.ndarray:
        return self.twin.tip_position()


def variant_plant(variant, robot, *, dt_s: float, twin=None, rig: RigConfig | None = None):
    """The twin plant ``variant`` (a ``tasks.plants.PlantVariant``) is, at the control period
    ``dt_s`` [s]: with ``variant.cascade`` a ``CascadePlant`` on ``rig`` (default
    configs/rig.toml) with the variant's camera, twin parameters and payload, else
    ``variant.make(robot, "twin", ...)``. ``twin``: a ``sim.twin.Twin`` of ``robot`` to reuse
    (for a cascade one whose timestep divides the rig's inner period, ``TIMESTEP_S``; its
    parameters are set here)."""
    if not variant.cascade:
        return variant.make(robot, "twin", dt_s=dt_s, twin=twin)
    from tdcr_twin.sim.model import ModelOptions
    from tdcr_twin.sim.twin import Twin

    twin = Twin(robot, ModelOptions(timestep_s=TIMESTEP_S)) if twin is None else twin
    twin.set_parameters(**variant.twin_parameters)  # from the nominal model
    return CascadePlant(twin, rig, dt_s=dt_s, camera=variant.camera, rng=np.random.default_rng(variant.seed),
                        tip_payload_kg=variant.tip_payload_kg)
