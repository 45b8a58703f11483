"""Plants: one interface over the PCC model, the MuJoCo twin (and, later, the real rig).

A plant takes tendon tensions for one control period and returns a measurement::

    m = plant.reset()                 # straight arm, no tension
    m = plant.apply(tensions_n)       # one control period later
    m.tip_m, m.tendon_lengths_m, m.tensions_n, m.time_s

Optional measurement noise (Gaussian, on the tip, from an explicit Generator) and delay
(whole control periods, on the tip) model a camera.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from ..pcc.statics import PCCStatics
from ..robot import Robot

__all__ = ["Measurement", "PCCPlant", "TwinPlant"]


@dataclass(frozen=True)
class Measurement:
    time_s: float
    tip_m: np.ndarray
    tendon_lengths_m: np.ndarray
    tensions_n: np.ndarray


class _Camera:
    """Noise and delay on the measured tip."""

    def __init__(self, noise_m: float, delay_steps: int, rng):
        if not noise_m >= 0:
            raise ValueError(f"noise_m must be >= 0, got {noise_m}")
        if isinstance(delay_steps, bool) or not isinstance(delay_steps, int) or delay_steps < 0:
            raise ValueError(f"delay_steps must be an integer >= 0, got {delay_steps!r}")
        if noise_m > 0 and not isinstance(rng, np.random.Generator):
            raise ValueError("measurement noise needs rng=np.random.default_rng(seed)")
        self.noise_m, self.delay, self.rng = noise_m, delay_steps, rng
        self.buffer: deque = deque()

    def reset(self):
        self.buffer.clear()

    def see(self, tip):
        self.buffer.append(np.array(tip, dtype=float))
        while len(self.buffer) > self.delay + 1:
            self.buffer.popleft()
        seen = self.buffer[0].copy()
        if self.noise_m > 0:
            seen += self.rng.normal(0.0, self.noise_m, 3)
        return seen


class PCCPlant:
    """Quasi-static plant, as in the paper's simulation: each period solves the PCC statics
    for the commanded tensions, warm-started from the previous period."""

    def __init__(self, robot: Robot, *, dt_s: float = 0.05, noise_m: float = 0.0, delay_steps: int = 0,
                 rng: np.random.Generator | None = None, moment_point: str = "start"):
        if not dt_s > 0:
            raise ValueError(f"dt_s must be > 0, got {dt_s}")
        self.robot, self.dt_s = robot, float(dt_s)
        self.statics = PCCStatics(robot, moment_point=moment_point)
        self.camera = _Camera(noise_m, delay_steps, rng)
        self.reset()

    def reset(self) -> Measurement:
        self.time_s = 0.0
        self.camera.reset()
        self._shape = self.statics.solve(np.zeros(self.robot.n_tendons))
        return self._measure()

    def apply(self, tensions_n) -> Measurement:
        T = np.asarray(tensions_n, dtype=float)
        wl = self.robot.tendons.working_limit_n
        if T.shape != (self.robot.n_tendons,) or not np.all(np.isfinite(T)) or T.min() < 0 or T.max() > wl:
            raise ValueError(f"tensions must be {self.robot.n_tendons} finite values in [0, {wl}] N, got {T}")
        self._shape = self.statics.solve(T, warm_start=self._shape)
        self.time_s += self.dt_s
        return self._measure()

    def _measure(self) -> Measurement:
        s = self._shape
        return Measurement(self.time_s, self.camera.see(s.tip_m), s.tendon_lengths_m.copy(), s.tensions_n.copy())

    @property
    def true_tip_m(self) -> np.ndarray:
        return self._shape.tip_m.copy()


class TwinPlant:
    """MuJoCo dynamics: each control period holds the tensions for several physics steps."""

    def __init__(self, robot_or_twin, *, dt_s: float = 0.05, noise_m: float = 0.0, delay_steps: int = 0,
                 rng: np.random.Generator | None = None):
        from ..sim.twin import Twin

        self.twin = robot_or_twin if isinstance(robot_or_twin, Twin) else Twin(robot_or_twin)
        steps = dt_s / self.twin.timestep_s
        if not (dt_s > 0 and abs(steps - round(steps)) < 1e-9 and round(steps) >= 1):
            raise ValueError(f"dt_s ({dt_s}) must be a positive multiple of the twin's timestep "
                             f"({self.twin.timestep_s})")
        self.steps = int(round(steps))
        self.dt_s = float(dt_s)
        self.robot = self.twin.robot
        self.camera = _Camera(noise_m, delay_steps, rng)
        self.reset()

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
        return Measurement(t.time_s, self.camera.see(t.tip_position()), t.tendon_lengths(), t.tendon_tensions())

    @property
    def true_tip_m(self) -> np.ndarray:
        return self.twin.tip_position()
