"""Plants: one interface over the PCC model, the MuJoCo twin (and, later, the real rig).

A plant takes tendon tensions for one control period and returns a measurement::

    m = plant.reset()                 # straight arm, no tension
    m = plant.apply(tensions_n)       # one control period later
    m.tip_m, m.tendon_lengths_m, m.tensions_n, m.time_s

The tip is what a camera shows (``camera.CameraModel``: latency, jitter, frame rate,
noise, dropped frames; the default is the ideal camera), with its age (``tip_age_s``: the
time since the frame's capture, as a camera's timestamp gives it). ``tip_payload_kg`` hangs
a mass on the tip (the twin: on its last disk; the PCC plant: its weight as a tip force).

``PlantVariant`` names one plant the robot may be (camera, the twin's physical parameters,
payload) and makes it: the robustness benchmark's and the gain searches' family member::

    v = PlantVariant("delay 100 ms", camera=CameraModel(latency_s=0.1))
    plant = v.make(robot, "twin")
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..pcc.statics import PCCStatics
from ..robot import Robot
from .camera import Camera, CameraModel

__all__ = ["Measurement", "PCCPlant", "PlantVariant", "TwinPlant"]


@dataclass(frozen=True)
class Measurement:
    """One period's measurement: time [s], the camera's tip [m] and its age [s], tendon
    lengths [m] and tensions [N] (the servos' and load cells', not delayed)."""

    time_s: float
    tip_m: np.ndarray
    tendon_lengths_m: np.ndarray
    tensions_n: np.ndarray
    tip_age_s: float = 0.0


def _payload(value) -> float:
    v = float(value) if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool) \
        else float("nan")
    if not (np.isfinite(v) and v >= 0):
        raise ValueError(f"tip_payload_kg must be a finite mass >= 0 [kg], got {value!r}")
    return v


class PCCPlant:
    """Quasi-static plant, as in the paper's simulation: each period solves the PCC statics
    for the commanded tensions, warm-started from the previous period."""

    def __init__(self, robot: Robot, *, dt_s: float = 0.05, camera: CameraModel | None = None,
                 rng: np.random.Generator | None = None, moment_point: str = "start", tip_payload_kg: float = 0.0):
        if not dt_s > 0:
            raise ValueError(f"dt_s must be > 0, got {dt_s}")
        self.robot, self.dt_s = robot, float(dt_s)
        self.statics = PCCStatics(robot, moment_point=moment_point)
        self.camera = Camera(camera, rng)
        self.set_payload(tip_payload_kg)
        self.reset()

    def set_payload(self, tip_payload_kg: float) -> None:
        """A mass [kg] on the tip from the next period on: its weight, a tip force along the
        robot's gravity."""
        self.tip_payload_kg = _payload(tip_payload_kg)
        g = np.asarray(self.robot.gravity_m_s2, dtype=float)
        self._tip_force = self.tip_payload_kg * g if self.tip_payload_kg > 0 else None

    def reset(self) -> Measurement:
        self.time_s = 0.0
        self.camera.reset()
        self._shape = self.statics.solve(np.zeros(self.robot.n_tendons), tip_force_n=self._tip_force)
        return self._measure()

    def apply(self, tensions_n) -> Measurement:
        T = np.asarray(tensions_n, dtype=float)
        wl = self.robot.tendons.working_limit_n
        if T.shape != (self.robot.n_tendons,) or not np.all(np.isfinite(T)) or T.min() < 0 or T.max() > wl:
            raise ValueError(f"tensions must be {self.robot.n_tendons} finite values in [0, {wl}] N, got {T}")
        self._shape = self.statics.solve(T, warm_start=self._shape, tip_force_n=self._tip_force)
        self.time_s += self.dt_s
        return self._measure()

    def _measure(self) -> Measurement:
        s = self._shape
        self.camera.record(self.time_s, s.tip_m)
        tip, age = self.camera.see(self.time_s)
        return Measurement(self.time_s, tip, s.tendon_lengths_m.copy(), s.tensions_n.copy(), age)

    @property
    def true_tip_m(self) -> np.ndarray:
        return self._shape.tip_m.copy()


class TwinPlant:
    """MuJoCo dynamics: each control period holds the tensions for several physics steps.
    Given a robot, the twin's timestep is the largest up to the default that divides ``dt_s``
    (``ModelOptions.for_period``); a twin given must have one that does."""

    def __init__(self, robot_or_twin, *, dt_s: float = 0.05, camera: CameraModel | None = None,
                 rng: np.random.Generator | None = None, tip_payload_kg: float = 0.0):
        from ..sim.model import ModelOptions
        from ..sim.twin import Twin

        self.twin = robot_or_twin if isinstance(robot_or_twin, Twin) else \
            Twin(robot_or_twin, ModelOptions().for_period(dt_s))
        steps = dt_s / self.twin.timestep_s
        if not (dt_s > 0 and abs(steps - round(steps)) < 1e-9 and round(steps) >= 1):
            raise ValueError(f"dt_s ({dt_s}) must be a positive multiple of the twin's timestep "
                             f"({self.twin.timestep_s})")
        self.steps = int(round(steps))
        self.dt_s = float(dt_s)
        self.robot = self.twin.robot
        self.camera = Camera(camera, rng)
        self.set_payload(tip_payload_kg)
        self.reset()

    def set_payload(self, tip_payload_kg: float) -> None:
        """A mass [kg] on the tip (on the last disk, at its centre) from now on; the arm's
        state is kept (``Twin.set_payload``)."""
        self.tip_payload_kg = _payload(tip_payload_kg)
        self.twin.set_payload(self.tip_payload_kg)

    def reset(self) -> Measurement:
        self.twin.reset()
        self.camera.reset()
        return self._measure()

    def apply(self, tensions_n) -> Measurement:
        self.twin.set_tensions(tensions_n)
        self.twin.step(self.steps)
        return self._measure()

    def _measure(self) -> Measurement:
        t = self.twin
        self.camera.record(t.time_s, t.tip_position())
        tip, age = self.camera.see(t.time_s)
        return Measurement(t.time_s, tip, t.tendon_lengths(), t.tendon_tensions(), age)

    @property
    def true_tip_m(self) -> np.ndarray:
        return self.twin.tip_position()


@dataclass(frozen=True)
class PlantVariant:
    """One plant the robot may be: ``camera`` (None: the ideal one), ``twin_parameters``
    (``Twin.set_parameters`` keywords: damping_scale, stiffness_scale, disk_mass_scale,
    tendon_friction_n; the twin only), ``tip_payload_kg``, ``seed`` (of the camera's jitter,
    noise and drops) and ``cascade``: the twin driven through the rig's inner tension loop and
    servos, as ``hardware.run`` drives the robot (``tdcr_twin.rig.cascade_plant.variant_plant``
    builds it; ``make`` refuses it). ``make`` builds it afresh, so that every run starts from
    the same plant."""

    name: str = "nominal"
    camera: CameraModel | None = None
    twin_parameters: dict = field(default_factory=dict)
    tip_payload_kg: float = 0.0
    seed: int = 0
    cascade: bool = False

    def make(self, robot: Robot, plant: str = "twin", *, dt_s: float = 0.05, twin=None):
        """The plant ("pcc" or "twin"; ``twin``: a ``sim.twin.Twin`` of ``robot`` to reuse, its
        parameters set here) of this variant."""
        if self.cascade:
            raise ValueError(f"plant variant {self.name!r} runs through the rig's cascade: build it with "
                             "tdcr_twin.rig.cascade_plant.variant_plant")
        rng = np.random.default_rng(self.seed)
        if plant == "pcc":
            if self.twin_parameters:
                raise ValueError(f"plant variant {self.name!r} sets the twin's parameters "
                                 f"({', '.join(self.twin_parameters)}); the PCC plant has none of them")
            return PCCPlant(robot, dt_s=dt_s, camera=self.camera, rng=rng, tip_payload_kg=self.tip_payload_kg)
        if plant != "twin":
            raise ValueError(f"plant must be 'pcc' or 'twin', got {plant!r}")
        from ..sim.model import ModelOptions
        from ..sim.twin import Twin

        twin = Twin(robot, ModelOptions().for_period(dt_s)) if twin is None else twin
        twin.nominal()
        if self.twin_parameters:
            twin.set_parameters(**self.twin_parameters)
        return TwinPlant(twin, dt_s=dt_s, camera=self.camera, rng=rng, tip_payload_kg=self.tip_payload_kg)
