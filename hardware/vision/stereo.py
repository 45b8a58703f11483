"""The tip position from the two cameras: the latest frame of each -> marker pixels ->
triangulation, with every reason a reading is not to be trusted.

    with Camera(CameraConfig("/dev/video0")) as cam_a, Camera(CameraConfig("/dev/video2")) as cam_b:
        tracker = StereoTracker((cam_a, cam_b), (CameraModel.load("cam_a.json"),
                                                 CameraModel.load("cam_b.json")), MarkerConfig())
        reading = tracker.read()          # TipReading: t_s, tip_m (3,) [m], valid, reason, ...
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .camera_model import CameraModel, triangulate
from .marker import MarkerConfig, detect_marker

__all__ = ["TipReading", "StereoTracker"]


@dataclass(frozen=True)
class TipReading:
    """One stereo measurement of the tip marker.

    t_s: time.monotonic() of the older of the two frames [s] (NaN if a camera timed out).
    tip_m: (3,) marker centre in the base frame [m]; NaN unless valid.
    valid: True only when both cameras saw the marker, the frames are close enough in time
        and fresh, and the reprojection error is within bounds.
    reason: why the reading is not valid ('' when it is).
    reprojection_px: (2,) reprojection error in each view [px] (NaN when not triangulated).
    uv_px: (2, 2) marker pixel (u, v) in each view (NaN rows where it was not found).
    seqs: (2,) frame sequence numbers used (-1 where a camera gave no frame).
    """

    t_s: float
    tip_m: np.ndarray
    valid: bool
    reason: str
    reprojection_px: np.ndarray
    uv_px: np.ndarray
    seqs: tuple[int, int]


class StereoTracker:
    """The tip position from two cameras: latest frames -> marker pixels -> triangulation.

    cameras: two objects with ``read(timeout_s) -> Frame | None`` (``Camera``).
    models: their two ``CameraModel`` (same order; sizes must match the frames).
    marker: the segmentation settings.
    max_reprojection_px: largest accepted reprojection error in either view [px]; more means
        the two pixels are not the same point (a reflection, a wrong blob, a moved camera).
    max_skew_s: largest accepted time between the two frames [s].
    max_age_s: largest accepted age of the older frame when the reading is made [s].
    timeout_s: how long ``read`` waits for a new frame from each camera [s].

    A reading is never made up: a timed-out camera, a lost marker, frames too far apart or
    too old, or a large reprojection error give ``valid=False`` with the reason.
    """

    def __init__(self, cameras: Sequence, models: Sequence[CameraModel], marker: MarkerConfig = MarkerConfig(), *,
                 max_reprojection_px: float = 3.0, max_skew_s: float = 0.05, max_age_s: float = 0.25,
                 timeout_s: float = 0.5):
        if len(cameras) != 2 or len(models) != 2:
            raise ValueError(f"StereoTracker needs two cameras and two models, got {len(cameras)} and {len(models)}")
        for m in models:
            if not isinstance(m, CameraModel):
                raise TypeError(f"models must be CameraModel, got {type(m).__name__}")
        for c in cameras:
            if not callable(getattr(c, "read", None)):
                raise TypeError(f"cameras must have read(timeout_s), got {type(c).__name__}")
        if not isinstance(marker, MarkerConfig):
            raise TypeError(f"marker must be a MarkerConfig, got {type(marker).__name__}")
        for name, v in (("max_reprojection_px", max_reprojection_px), ("max_skew_s", max_skew_s),
                        ("max_age_s", max_age_s), ("timeout_s", timeout_s)):
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        self.cameras = tuple(cameras)
        self.models = tuple(models)
        self.marker = marker
        self.max_reprojection_px = float(max_reprojection_px)
        self.max_skew_s = float(max_skew_s)
        self.max_age_s = float(max_age_s)
        self.timeout_s = float(timeout_s)

    def _name(self, i: int) -> str:
        cfg = getattr(self.cameras[i], "config", None)
        return f"camera {i} ({cfg.name})" if cfg is not None else f"camera {i}"

    def read(self) -> TipReading:
        """Wait for a new frame from each camera and measure the tip in them."""
        nan2 = np.full(2, np.nan)
        frames = [c.read(self.timeout_s) for c in self.cameras]
        seqs = tuple(f.seq if f is not None else -1 for f in frames)
        uv = np.full((2, 2), np.nan)

        def invalid(reason: str, t_s: float, reproj=nan2) -> TipReading:
            return TipReading(t_s=t_s, tip_m=np.full(3, np.nan), valid=False, reason=reason,
                              reprojection_px=np.array(reproj, dtype=float), uv_px=uv.copy(), seqs=seqs)

        lost = [i for i, f in enumerate(frames) if f is None]
        if lost:
            return invalid(" and ".join(f"{self._name(i)}: no new frame within {self.timeout_s:g} s" for i in lost),
                           float("nan"))
        # the second camera's frame may be newer: if the first is too old for it, take a newer one
        if frames[1].t_s - frames[0].t_s > self.max_skew_s:
            newer = self.cameras[0].read(self.max_skew_s)
            if newer is not None:
                frames[0] = newer
        elif frames[0].t_s - frames[1].t_s > self.max_skew_s:
            newer = self.cameras[1].read(self.max_skew_s)
            if newer is not None:
                frames[1] = newer
        seqs = (frames[0].seq, frames[1].seq)
        t_s = min(f.t_s for f in frames)
        skew = abs(frames[0].t_s - frames[1].t_s)
        if skew > self.max_skew_s:
            return invalid(f"frames {skew * 1e3:.0f} ms apart (max {self.max_skew_s * 1e3:.0f} ms)", t_s)
        for i, (f, m) in enumerate(zip(frames, self.models, strict=True)):
            h, w = f.image.shape[:2]
            if (w, h) != (m.width, m.height):
                return invalid(f"{self._name(i)}: frame {w}x{h} but its camera model is for {m.width}x{m.height}",
                               t_s)
            found = detect_marker(f.image, self.marker)
            if found is not None:
                uv[i] = found
        missing = [i for i in range(2) if not np.all(np.isfinite(uv[i]))]
        if missing:
            return invalid(" and ".join(f"{self._name(i)}: marker not found" for i in missing), t_s)
        xyz, reproj = triangulate(self.models, uv)
        if not np.all(np.isfinite(xyz)):
            return invalid("triangulation failed (rays parallel)", t_s, reproj)
        depth = [float(m.to_camera(xyz[None])[0, 2]) for m in self.models]
        if min(depth) <= 0:
            return invalid("triangulated point behind a camera", t_s, reproj)
        if reproj.max() > self.max_reprojection_px:
            return invalid(f"reprojection error {reproj.max():.1f} px > {self.max_reprojection_px:g} px "
                           "(the two views disagree)", t_s, reproj)
        age = time.monotonic() - t_s
        if age > self.max_age_s:
            return invalid(f"frames {age * 1e3:.0f} ms old (max {self.max_age_s * 1e3:.0f} ms)", t_s, reproj)
        return TipReading(t_s=t_s, tip_m=xyz, valid=True, reason="", reprojection_px=reproj, uv_px=uv, seqs=seqs)
