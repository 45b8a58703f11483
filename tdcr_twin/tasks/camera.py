"""The tip as a camera sees it: late, only at its frame rate, noisy, with frames lost.

A real rig measures the tip with USB cameras (the paper's has two): each frame is exposed at
a capture time, reaches the controller ``latency_s`` later (exposure, readout, USB, marker
detection, triangulation; 30-80 ms for a 20-30 fps webcam pipeline), with a jitter, and
some frames never arrive. The plants (``plants.PCCPlant``, ``plants.TwinPlant``) record
the true tip after every control period (``Camera.record``) and ask, at each measurement,
for the newest frame that has arrived (``Camera.see``)::

    capture times   t_c = k / fps                 (k = 0, 1, ...; fps None: every record)
    arrival         t_a = t_c + latency_s + U(0, jitter_s)
    seen at t       the tip at the largest t_c with t_a <= t, not dropped, + N(0, noise_m^2) per axis

The tip at a capture time between two records is interpolated linearly (the plants record
once a control period, 50 ms: the tip moves smoothly over that). Before any frame has
arrived the camera shows the first recorded tip (the arm at rest). A frame's jitter, loss
and noise are drawn once, in the order of the frames, from the camera's own Generator: the
same seed gives the same frames whatever asks for them. ``CameraModel()`` is the ideal
camera (the tip of the same period, exactly).

``latency_s`` a whole number of control periods with ``fps=None`` is the same as delaying
the tip by that many periods.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

__all__ = ["CameraModel", "Camera"]

_EPS_S = 1e-9  # times within this of each other are the same instant


def _number(name: str, value, *, low: float = 0.0, high: float = math.inf, closed_high: bool = True) -> float:
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    v = float(value) if ok else math.nan
    if not (math.isfinite(v) and v >= low and (v <= high if closed_high else v < high)):
        bounds = f">= {low:g}" + ("" if high == math.inf else f" and {'<=' if closed_high else '<'} {high:g}")
        raise ValueError(f"{name} must be a finite number {bounds}, got {value!r}")
    return v


@dataclass(frozen=True)
class CameraModel:
    """latency_s: from a frame's capture to its arrival [s]; jitter_s: each frame arrives a
    further U(0, jitter_s) later [s]; fps: frames per second (None: one frame at every
    control period, captured at its end); noise_m: Gaussian noise per axis on each frame
    [m]; drop_rate: the probability that a frame never arrives, in [0, 1)."""

    latency_s: float = 0.0
    jitter_s: float = 0.0
    fps: float | None = None
    noise_m: float = 0.0
    drop_rate: float = 0.0

    def __post_init__(self):
        _number("latency_s", self.latency_s)
        _number("jitter_s", self.jitter_s)
        _number("noise_m", self.noise_m)
        _number("drop_rate", self.drop_rate, high=1.0, closed_high=False)
        if self.fps is not None and not _number("fps", self.fps) > 0:
            raise ValueError(f"fps must be a finite number > 0 or None, got {self.fps!r}")

    @property
    def random(self) -> bool:
        """Whether the frames need random draws (jitter, loss or noise)."""
        return self.jitter_s > 0 or self.noise_m > 0 or self.drop_rate > 0

    @property
    def span_s(self) -> float:
        """How far back a measurement can reach [s]: the latency, the jitter and one frame."""
        return self.latency_s + self.jitter_s + (0.0 if self.fps is None else 1.0 / self.fps)


class Camera:
    """A ``CameraModel`` over the true tip that a plant records (module docstring)."""

    def __init__(self, model: CameraModel | None = None, rng: np.random.Generator | None = None):
        self.model = CameraModel() if model is None else model
        if not isinstance(self.model, CameraModel):
            raise ValueError(f"camera must be a CameraModel, got {type(model).__name__}")
        if self.model.random and not isinstance(rng, np.random.Generator):
            raise ValueError("a camera with jitter, noise or dropped frames needs rng=np.random.default_rng(seed)")
        self.rng = rng
        self.reset()

    def reset(self) -> None:
        """No frames and no history (the plant records its first tip next). The frames'
        draws go on from where the Generator is: a new episode sees new frames."""
        self._history: deque = deque()  # (t_s, tip) as recorded
        self._frames: list = []  # (capture t_s, arrival t_s, dropped, noise (3,)) in capture order
        self._first = None
        self._newest = None  # index of the newest frame seen so far (frames never go back)

    def record(self, t_s: float, tip_m) -> None:
        """The true tip at time ``t_s`` (increasing from one call to the next)."""
        tip = np.array(tip_m, dtype=float)
        if self._history and t_s <= self._history[-1][0] + _EPS_S:
            raise ValueError(f"camera records must advance in time: {t_s} after {self._history[-1][0]}")
        if self._first is None:
            self._first = tip.copy()
        self._history.append((float(t_s), tip))
        if self.model.fps is None:
            self._add_frame(float(t_s))
        else:
            period = 1.0 / self.model.fps
            k = len(self._frames)
            while k * period <= t_s + _EPS_S:
                self._add_frame(k * period)
                k += 1
        horizon = t_s - self.model.span_s - 1.0  # keep what a measurement can still ask for
        while len(self._history) > 2 and self._history[1][0] < horizon:
            self._history.popleft()

    def _add_frame(self, t_c: float) -> None:
        m = self.model
        jitter = m.jitter_s * self.rng.random() if m.jitter_s > 0 else 0.0
        dropped = bool(m.drop_rate > 0 and self.rng.random() < m.drop_rate)
        noise = self.rng.normal(0.0, m.noise_m, 3) if m.noise_m > 0 else np.zeros(3)
        self._frames.append((t_c, t_c + m.latency_s + jitter, dropped, noise))

    def see(self, t_s: float) -> tuple[np.ndarray, float]:
        """(tip (3,), age [s]) of the newest frame that has arrived by ``t_s`` and was not
        dropped: its tip, and ``t_s`` less its capture time (a camera's frame timestamp
        gives a controller this age; ``hardware.run`` logs it as ``tip_age_s``). Before any
        frame has arrived: the first recorded tip, aged since it was recorded."""
        if self._first is None:
            raise RuntimeError("the camera has recorded no tip yet")
        stop = -1 if self._newest is None else self._newest
        for i in range(len(self._frames) - 1, stop, -1):  # newest capture first
            _, t_a, dropped, _ = self._frames[i]
            if t_a <= t_s + _EPS_S and not dropped:
                self._newest = i
                break
        if self._newest is None:
            return self._first.copy(), max(0.0, t_s - self._history[0][0]) if self._history else 0.0
        t_c, _, _, noise = self._frames[self._newest]  # frames never go back: a late older one is ignored
        return self._tip_at(t_c) + noise, max(0.0, t_s - t_c)

    def _tip_at(self, t_s: float) -> np.ndarray:
        h = self._history
        for i in range(len(h) - 1, 0, -1):
            t0, p0 = h[i - 1]
            if t0 <= t_s + _EPS_S:
                t1, p1 = h[i]
                w = min(1.0, max(0.0, (t_s - t0) / (t1 - t0)))
                return p0 + w * (p1 - p0)
        return h[0][1].copy()
