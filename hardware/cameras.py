"""The rig's two tip cameras: capture, marker segmentation, camera models, stereo triangulation.

    with Camera(CameraConfig("/dev/video0")) as cam_a, Camera(CameraConfig("/dev/video2")) as cam_b:
        tracker = StereoTracker((cam_a, cam_b), (CameraModel.load("cam_a.json"),
                                                 CameraModel.load("cam_b.json")), MarkerConfig())
        reading = tracker.read()          # TipReading: t_s, tip_m (3,) [m], valid, reason, ...

Pixel convention (OpenCV's): pixel (u, v) = (column, row), the centre of the top-left pixel is
(0, 0). A camera model maps a point p of the robot's base frame (origin at the base disk
centre, z along the undeflected backbone) into the camera frame (x right, y down, z forward)
as ``p_c = R p + t`` and then into the image through the pinhole ``K`` and OpenCV's
distortion (k1, k2, p1, p2, k3).

``Camera`` runs one background thread per camera that keeps grabbing and holds only the
latest frame, so a reader never gets a frame that waited in a driver queue; each frame is
stamped with ``time.monotonic()`` at its arrival and a sequence number.
"""

from __future__ import annotations

import json
import math
import re
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

__all__ = [
    "CameraError",
    "CameraConfig",
    "Frame",
    "Camera",
    "MarkerConfig",
    "detect_marker",
    "CameraModel",
    "CameraModelError",
    "triangulate",
    "TipReading",
    "StereoTracker",
]

_URL = re.compile(r"^[a-z][a-z0-9+.-]*://", re.IGNORECASE)


class CameraError(RuntimeError):
    """A camera could not be opened or stopped delivering; the message names the source and
    what to check."""


class CameraModelError(ValueError):
    """A camera model (or its JSON file) is malformed; the message says which field and why."""


# --- capture --------------------------------------------------------------------------------
@dataclass(frozen=True)
class CameraConfig:
    """How to open one camera.

    source: a V4L2 device index (0), a device path ('/dev/video2') or a stream URL
        ('http://127.0.0.1:8080/cam_xz.mjpg', what the emulator serves).
    width, height: frame size [px]; a device is asked for it, and every source must deliver
        it (a camera model holds for one resolution only).
    fps: frame rate asked of a device [1/s] (a stream sends at its own rate).
    fourcc: pixel format asked of a device ('MJPG': compressed, so two cameras fit on USB 2).
    buffer_size: driver queue length asked of a device (1: no stale frames queue up).
    open_timeout_s: how long opening and the first frame may take [s].
    read_timeout_s: how long the grabber waits in one blocking read of a stream before it
        reconnects [s] (bounds how long ``close`` can take).
    name: label used in messages and readings (default: the source).
    """

    source: int | str
    width: int = 640
    height: int = 480
    fps: float = 30.0
    fourcc: str = "MJPG"
    buffer_size: int = 1
    open_timeout_s: float = 5.0
    read_timeout_s: float = 1.0
    name: str = ""

    def __post_init__(self):
        src = self.source
        if isinstance(src, bool) or not isinstance(src, (int, str)):
            raise ValueError(f"source must be a device index, a /dev/video path or a URL, got {src!r}")
        if isinstance(src, int) and src < 0:
            raise ValueError(f"a device index must be >= 0, got {src}")
        if isinstance(src, str):
            if not src.strip():
                raise ValueError("source must not be empty")
            if src.isdigit():
                object.__setattr__(self, "source", int(src))
            elif not (_URL.match(src) or src.startswith("/dev/")):
                raise ValueError(f"source {src!r} is neither a device index, a /dev/... path nor a URL "
                                 "(scheme://host/...)")
        for name in ("width", "height", "buffer_size"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        for name in ("fps", "open_timeout_s", "read_timeout_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (v > 0 and math.isfinite(v)):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if not (isinstance(self.fourcc, str) and len(self.fourcc) == 4):
            raise ValueError(f"fourcc must be a four-character code such as 'MJPG', got {self.fourcc!r}")
        if not self.name:
            object.__setattr__(self, "name", str(self.source))

    @property
    def is_url(self) -> bool:
        """True for a network stream (FFMPEG backend), False for a V4L2 device."""
        return isinstance(self.source, str) and bool(_URL.match(self.source))

    @property
    def device_path(self) -> str | None:
        """The /dev path of a device source (index n -> /dev/video<n>), None for a URL."""
        if self.is_url:
            return None
        return f"/dev/video{self.source}" if isinstance(self.source, int) else self.source


@dataclass(frozen=True)
class Frame:
    """One captured image: image (height, width, 3) uint8 BGR; t_s: time.monotonic() when it
    arrived [s]; seq: its number in this camera's stream (1, 2, ...; gaps are frames that
    were replaced before anybody read them)."""

    image: np.ndarray = field(repr=False)
    t_s: float
    seq: int


class Camera:
    """A camera read through OpenCV with a grabber thread that keeps only the latest frame.

    Devices open with the V4L2 backend, the configured fourcc, size, rate and a driver queue
    of ``buffer_size``; URLs open with the FFMPEG backend. The constructor returns once the
    first frame has arrived, and raises ``CameraError`` naming the source and what to check
    when the camera is missing, cannot be opened, delivers another size or sends nothing.
    A stream that stalls is reopened by the grabber; ``read`` meanwhile times out.
    """

    def __init__(self, config: CameraConfig):
        if not isinstance(config, CameraConfig):
            raise TypeError(f"Camera needs a CameraConfig, got {type(config).__name__}")
        self.config = config
        self._cond = threading.Condition()
        self._latest: Frame | None = None
        self._returned_seq = 0
        self._seq = 0
        self._stop = threading.Event()
        self._error: str = ""
        cap = self._open()
        try:
            ok, image = self._first_frame(cap)
        except BaseException:
            cap.release()
            raise
        self._store(image)
        self._thread = threading.Thread(target=self._grab_loop, args=(cap,), name=f"camera {config.name}",
                                        daemon=True)
        self._thread.start()

    # --- opening -------------------------------------------------------------------------
    def _open(self) -> cv2.VideoCapture:
        c = self.config
        if c.is_url:
            ms = int(1000 * c.open_timeout_s)
            params = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, ms, cv2.CAP_PROP_READ_TIMEOUT_MSEC, int(1000 * c.read_timeout_s)]
            cap = cv2.VideoCapture(c.source, cv2.CAP_FFMPEG, params)
            if not cap.isOpened():
                cap.release()
                raise CameraError(f"camera {c.name}: cannot open the stream {c.source} (FFMPEG backend); check that "
                                  "the server (the emulator or the camera's streamer) is running, the host, port and "
                                  "path are right, and it serves MJPEG")
            return cap
        path = c.device_path
        if not Path(path).exists():
            present = sorted(str(p) for p in Path("/dev").glob("video*"))
            raise CameraError(f"camera {c.name}: no device {path}; check that the camera is plugged in and which "
                              f"/dev/video node it got (v4l2-ctl --list-devices); present: {present or 'none'}")
        cap = cv2.VideoCapture(c.source if isinstance(c.source, int) else path, cv2.CAP_V4L2)
        if not cap.isOpened():
            cap.release()
            raise CameraError(f"camera {c.name}: {path} exists but V4L2 cannot open it; check the permissions (the "
                              "user must be in the 'video' group), that no other program holds the camera, and that "
                              "it is a capture node (v4l2-ctl -d DEV --all)")
        cap.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter_fourcc(*c.fourcc))
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, c.width)
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, c.height)
        cap.set(cv2.CAP_PROP_FPS, float(c.fps))
        cap.set(cv2.CAP_PROP_BUFFERSIZE, c.buffer_size)
        return cap

    def _first_frame(self, cap) -> tuple[bool, np.ndarray]:
        c = self.config
        deadline = time.monotonic() + c.open_timeout_s
        while True:
            ok, image = cap.read()
            if ok and image is not None:
                break
            if time.monotonic() > deadline:
                raise CameraError(f"camera {c.name}: {c.source} opened but sent no frame within "
                                  f"{c.open_timeout_s:g} s; check the stream/cable and that the camera supports "
                                  f"{c.fourcc} {c.width}x{c.height} at {c.fps:g} fps (v4l2-ctl --list-formats-ext)")
            time.sleep(0.01)
        h, w = image.shape[:2]
        if (w, h) != (c.width, c.height):
            raise CameraError(f"camera {c.name}: {c.source} delivers {w}x{h} frames, the configuration asks for "
                              f"{c.width}x{c.height}; set width/height to a mode the camera supports "
                              "(v4l2-ctl --list-formats-ext) and calibrate at that size")
        return ok, image

    # --- grabbing ------------------------------------------------------------------------
    def _store(self, image: np.ndarray) -> None:
        t = time.monotonic()
        with self._cond:
            self._seq += 1
            self._latest = Frame(image=image, t_s=t, seq=self._seq)
            self._cond.notify_all()

    def _grab_loop(self, cap) -> None:
        """Grabber thread: owns ``cap`` from here on (OpenCV captures are not thread-safe)."""
        c = self.config
        failures = 0
        try:
            while not self._stop.is_set():
                ok, image = cap.read() if cap is not None else (False, None)
                if ok and image is not None and image.shape[1::-1] == (c.width, c.height):
                    failures = 0
                    self._error = ""
                    self._store(image)
                    continue
                failures += 1
                self._error = f"no frame from {c.source} ({failures} failed reads)"
                if failures >= 2:  # a stalled or broken stream: reopen it
                    if cap is not None:
                        cap.release()
                        cap = None
                    if self._stop.wait(min(0.2, c.read_timeout_s)):
                        break
                    try:
                        cap = self._open()
                    except CameraError as exc:
                        self._error = str(exc)
                        cap = None
                else:
                    self._stop.wait(0.005)
        finally:
            if cap is not None:
                cap.release()

    # --- reading -------------------------------------------------------------------------
    def read(self, timeout_s: float = 1.0) -> Frame | None:
        """The latest frame if it is newer than the one returned last, waiting up to
        ``timeout_s`` [s] for one; None on timeout (a stalled camera)."""
        if not (timeout_s >= 0 and math.isfinite(timeout_s)):
            raise ValueError(f"timeout_s must be a finite number >= 0, got {timeout_s!r}")
        if self._stop.is_set():
            raise CameraError(f"camera {self.config.name} is closed")
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while self._latest is None or self._latest.seq <= self._returned_seq:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(left)
            frame = self._latest
            self._returned_seq = frame.seq
            return frame

    @property
    def last_error(self) -> str:
        """Why the grabber is not getting frames ('' while it is)."""
        return self._error

    @property
    def is_open(self) -> bool:
        return not self._stop.is_set()

    def close(self) -> None:
        """Stop the grabber thread and release the device (idempotent)."""
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=self.config.read_timeout_s + self.config.open_timeout_s + 1.0)

    def __enter__(self) -> "Camera":
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False

    def __repr__(self) -> str:
        return f"Camera({self.config.name!r}, {self.config.width}x{self.config.height})"


# --- marker segmentation ------------------------------------------------------------------
@dataclass(frozen=True)
class MarkerConfig:
    """Segmentation of the tip marker (a coloured ball) in a BGR image.

    hsv_low, hsv_high: inclusive HSV bounds (OpenCV ranges: H 0-179, S and V 0-255). The
        defaults take the twin's yellow marker, rgba (1, 0.85, 0), H ~ 25, under any
        shading the rig's lights give, and nothing else in its scene.
    kernel_px: side of the elliptical kernel of the opening (removes specks) and closing
        (fills the specular highlight) [px]; 1 turns the morphology off.
    min_area_px, max_area_px: area bounds of the marker blob [px^2]; the largest blob within
        them is the marker.
    centre: how the centre is found. 'moments': centroid of the blob from its image
        moments. 'circle' (default): centre of the circle fitted (RANSAC, then least
        squares) to the blob's outline. The tip disk hides part of the ball from cameras
        that look up at it (the twin's: about half of it when the arm is straight); the
        centroid then sits on the visible part, 4-10 mm above the ball's centre, while the
        circle stays on the centre.
    circle_tol_px: distance of an outline point from the circle to count as on it [px].
    min_visible: with 'circle', the smallest fraction of the fitted disc the blob must
        cover [-]; a ball hidden more than that gives None (its visible sliver does not
        fix the centre), not a guess.
    """

    hsv_low: tuple[int, int, int] = (15, 100, 60)
    hsv_high: tuple[int, int, int] = (35, 255, 255)
    kernel_px: int = 3
    min_area_px: float = 12.0
    max_area_px: float = 40000.0
    centre: str = "circle"
    circle_tol_px: float = 1.0
    min_visible: float = 0.35

    def __post_init__(self):
        for name, top in (("hsv_low", (179, 255, 255)), ("hsv_high", (179, 255, 255))):
            v = getattr(self, name)
            if len(v) != 3 or any(isinstance(x, bool) or not isinstance(x, (int, np.integer)) for x in v):
                raise ValueError(f"{name} must be three integers (H, S, V), got {v!r}")
            if any(x < 0 or x > t for x, t in zip(v, top, strict=True)):
                raise ValueError(f"{name} {v} outside H 0-179, S 0-255, V 0-255")
            object.__setattr__(self, name, tuple(int(x) for x in v))
        if any(lo > hi for lo, hi in zip(self.hsv_low, self.hsv_high, strict=True)):
            raise ValueError(f"hsv_low {self.hsv_low} must not exceed hsv_high {self.hsv_high} in any channel")
        k = self.kernel_px
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            raise ValueError(f"kernel_px must be an integer >= 1, got {k!r}")
        if not (0 < self.min_area_px < self.max_area_px and math.isfinite(self.max_area_px)):
            raise ValueError(f"need 0 < min_area_px < max_area_px (finite), got {self.min_area_px}, {self.max_area_px}")
        if self.centre not in ("moments", "circle"):
            raise ValueError(f"centre must be 'moments' or 'circle', got {self.centre!r}")
        if not (self.circle_tol_px > 0 and math.isfinite(self.circle_tol_px)):
            raise ValueError(f"circle_tol_px must be a finite number > 0, got {self.circle_tol_px!r}")
        if not (0 <= self.min_visible <= 1):
            raise ValueError(f"min_visible must be within [0, 1], got {self.min_visible!r}")


def marker_mask(image_bgr: np.ndarray, cfg: MarkerConfig) -> np.ndarray:
    """(h, w) uint8 mask (255 = marker colour) after the HSV threshold, opening and closing."""
    img = np.asarray(image_bgr)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ValueError(f"expected a (h, w, 3) uint8 BGR image, got {img.dtype} {img.shape}")
    hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
    mask = cv2.inRange(hsv, np.array(cfg.hsv_low, np.uint8), np.array(cfg.hsv_high, np.uint8))
    if cfg.kernel_px > 1:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (cfg.kernel_px, cfg.kernel_px))
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, kernel)
    return mask


def _circle_lsq(pts: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares circle through points (n, 2): algebraic (Kasa) fit, then Gauss-Newton on
    the geometric distances. Returns (centre (2,), radius)."""
    x, y = pts[:, 0], pts[:, 1]
    A = np.stack([x, y, np.ones_like(x)], axis=1)
    b = x * x + y * y
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    c = sol[:2] / 2
    r = math.sqrt(max(sol[2] + c @ c, 1e-12))
    for _ in range(5):
        d = pts - c
        dist = np.maximum(np.linalg.norm(d, axis=1), 1e-12)
        J = np.column_stack([-d[:, 0] / dist, -d[:, 1] / dist, -np.ones_like(dist)])
        res = dist - r
        step, *_ = np.linalg.lstsq(J, -res, rcond=None)
        c, r = c + step[:2], r + step[2]
        if np.abs(step).max() < 1e-6:
            break
    return c, float(r)


def _circle_through(p: np.ndarray) -> tuple[np.ndarray, float] | None:
    """Circle through three points (3, 2), None if they are (nearly) collinear."""
    (ax, ay), (bx, by), (cx, cy) = p
    d = 2.0 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    if abs(d) < 1e-9:
        return None
    a2, b2, c2 = ax * ax + ay * ay, bx * bx + by * by, cx * cx + cy * cy
    ux = (a2 * (by - cy) + b2 * (cy - ay) + c2 * (ay - by)) / d
    uy = (a2 * (cx - bx) + b2 * (ax - cx) + c2 * (bx - ax)) / d
    centre = np.array([ux, uy])
    return centre, float(np.linalg.norm(p[0] - centre))


def _fit_circle(contour: np.ndarray, area: float, tol: float) -> tuple[np.ndarray, float] | None:
    """(centre (2,), radius) [px] of the circle that most outline points (n, 2) lie on, or None.

    RANSAC over point triples spread along the outline (a fixed-seed generator: the same
    image gives the same centre), then least squares on the inliers. The circle must hold at
    least the blob's area (a partly hidden ball shows less than its disc) and at most four
    times it, and its inliers must span more than half the circumference.
    """
    pts = contour.reshape(-1, 2).astype(float)
    n = len(pts)
    if n < 8:
        return None
    rng = np.random.default_rng(0)
    r_area = math.sqrt(area / math.pi)
    best, best_count = None, 0
    for _ in range(60):
        i = int(rng.integers(n))
        j = (i + int(rng.integers(n // 6, n // 2 + 1))) % n
        k = (j + int(rng.integers(n // 6, n // 2 + 1))) % n
        circ = _circle_through(pts[[i, j, k]])
        if circ is None:
            continue
        c, r = circ
        if not (0.9 * r_area <= r <= 2.0 * r_area):
            continue
        count = int(np.count_nonzero(np.abs(np.linalg.norm(pts - c, axis=1) - r) < tol))
        if count > best_count:
            best, best_count = (c, r), count
    if best is None:
        return None
    c, r = best
    for _ in range(2):
        inl = pts[np.abs(np.linalg.norm(pts - c, axis=1) - r) < tol]
        if len(inl) < 6:
            return None
        c, r = _circle_lsq(inl)
    # inliers must cover more than half the circle (a ball, not a patch of its outline)
    ang = np.arctan2(inl[:, 1] - c[1], inl[:, 0] - c[0])
    bins = np.unique(np.floor((ang + np.pi) / (2 * np.pi) * 24).astype(int) % 24)
    if len(bins) < 12 or not (0.9 * r_area <= r <= 2.0 * r_area):
        return None
    # the outline runs through the centres of the blob's boundary pixels, half a pixel inside
    return c, r + 0.5


def detect_marker(image_bgr: np.ndarray, cfg: MarkerConfig = MarkerConfig()) -> tuple[float, float] | None:
    """Pixel coordinates (u, v) of the marker centre in a BGR image (h, w, 3), or None.

    HSV threshold -> opening and closing -> outer contours -> the largest one whose area is
    within [min_area_px, max_area_px] -> its centre (``cfg.centre``: image-moments centroid,
    or the centre of the circle fitted to its outline). None when no blob qualifies or, with
    'circle', when no circle fits the outline or too little of the ball is visible.
    """
    mask = marker_mask(image_bgr, cfg)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    best, best_area = None, 0.0
    for cnt in contours:
        m = cv2.moments(cnt)
        area = m["m00"]
        # a contour's polygon area misses half a pixel all round: count the boundary too
        area_px = area + 0.5 * cv2.arcLength(cnt, True)
        if cfg.min_area_px <= area_px <= cfg.max_area_px and area_px > best_area:
            best, best_area = (cnt, m), area_px
    if best is None:
        return None
    cnt, m = best
    if m["m00"] <= 0:  # a one-pixel-wide blob: fall back to the mean of its pixels
        u, v = cnt.reshape(-1, 2).mean(axis=0)
        return float(u), float(v)
    if cfg.centre == "moments":
        return float(m["m10"] / m["m00"]), float(m["m01"] / m["m00"])
    fit = _fit_circle(cnt, best_area, cfg.circle_tol_px)
    if fit is None:
        return None
    c, r = fit
    if best_area < cfg.min_visible * math.pi * r * r:
        return None
    return float(c[0]), float(c[1])


# --- camera models ----------------------------------------------------------------------------
def _array(value, shape: tuple[int, ...], name: str) -> np.ndarray:
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise CameraModelError(f"{name} must be numbers of shape {shape}, got {value!r}") from exc
    if a.shape != shape:
        raise CameraModelError(f"{name} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise CameraModelError(f"{name} must be finite, got {a.tolist()}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class CameraModel:
    """A calibrated camera: base-frame points -> pixels.

    K: (3, 3) intrinsic matrix [px] (fx, fy > 0, skew 0 or small, K[2] = (0, 0, 1)).
    dist: (5,) OpenCV distortion (k1, k2, p1, p2, k3) [-].
    R, t: (3, 3) rotation and (3,) translation [m] with p_camera = R p_base + t (camera
        frame: x right, y down, z along the optical axis).
    width, height: the image size the model holds for [px].
    """

    K: np.ndarray
    dist: np.ndarray
    R: np.ndarray
    t: np.ndarray
    width: int
    height: int

    FORMAT = "tdcr-twin camera model 1"

    def __post_init__(self):
        K = _array(self.K, (3, 3), "K")
        dist = _array(self.dist, (5,), "dist")
        R = _array(self.R, (3, 3), "R")
        t = _array(self.t, (3,), "t")
        if not (K[0, 0] > 0 and K[1, 1] > 0) or not np.allclose(K[2], [0, 0, 1]) or K[1, 0] != 0 or K[2, :2].any():
            raise CameraModelError(f"K must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0, got {K.tolist()}")
        err = np.abs(R @ R.T - np.eye(3)).max()
        if err > 1e-6 or np.linalg.det(R) < 0:
            raise CameraModelError(f"R must be a rotation matrix (orthonormal, det +1); |R R^T - I| = {err:.2g}, "
                                   f"det = {np.linalg.det(R):.4g}")
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise CameraModelError(f"{name} must be an integer >= 1, got {v!r}")
            object.__setattr__(self, name, int(v))
        for name, a in (("K", K), ("dist", dist), ("R", R), ("t", t)):
            object.__setattr__(self, name, a)

    @property
    def P(self) -> np.ndarray:
        """(3, 4) projection matrix K [R | t] (distortion not included)."""
        return self.K @ np.column_stack([self.R, self.t])

    @property
    def centre_m(self) -> np.ndarray:
        """(3,) the camera's optical centre in the base frame [m]: -R^T t."""
        return -self.R.T @ self.t

    def to_camera(self, points_m) -> np.ndarray:
        """(n, 3) base-frame points [m] -> (n, 3) camera-frame points [m]."""
        p = np.asarray(points_m, dtype=float).reshape(-1, 3)
        return p @ self.R.T + self.t

    def project(self, points_m) -> np.ndarray:
        """(n, 3) base-frame points [m] -> (n, 2) pixel coordinates (u, v), distortion included."""
        p = np.asarray(points_m, dtype=float).reshape(-1, 3)
        if len(p) == 0:
            return np.zeros((0, 2))
        rvec, _ = cv2.Rodrigues(self.R)
        uv, _ = cv2.projectPoints(p, rvec, self.t, self.K, self.dist)
        return uv.reshape(-1, 2)

    def undistort(self, uv) -> np.ndarray:
        """(n, 2) measured pixels -> (n, 2) pixels of the ideal pinhole K (distortion removed)."""
        pts = np.asarray(uv, dtype=float).reshape(-1, 1, 2)
        if not self.dist.any():
            return pts.reshape(-1, 2).copy()
        return cv2.undistortPoints(pts, self.K, self.dist, P=self.K).reshape(-1, 2)

    # --- files ---------------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {"format": self.FORMAT, "width": self.width, "height": self.height, "K": self.K.tolist(),
                "dist": self.dist.tolist(), "R": self.R.tolist(), "t": self.t.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> "CameraModel":
        if not isinstance(d, dict):
            raise CameraModelError(f"a camera model is a JSON object, got {type(d).__name__}")
        if d.get("format") != cls.FORMAT:
            raise CameraModelError(f"'format' must be {cls.FORMAT!r}, got {d.get('format')!r}")
        need = ("K", "dist", "R", "t", "width", "height")
        missing = [k for k in need if k not in d]
        if missing:
            raise CameraModelError(f"missing field(s) {missing}; a camera model has {list(need)}")
        return cls(K=d["K"], dist=d["dist"], R=d["R"], t=d["t"], width=d["width"], height=d["height"])

    def save(self, path: str | Path, *, info: dict | None = None) -> Path:
        """Write the model as JSON; ``info`` (e.g. the calibration's RMS error) is stored
        alongside and ignored by ``load``."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        d = self.to_dict()
        if info:
            d["info"] = info
        path.write_text(json.dumps(d, indent=2) + "\n", encoding="utf-8")
        return path

    @classmethod
    def load(cls, path: str | Path) -> "CameraModel":
        """Read a model written by ``save``; a malformed file raises CameraModelError naming it."""
        path = Path(path)
        try:
            d = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise CameraModelError(f"{path}: no such camera model file") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise CameraModelError(f"{path}: not valid JSON ({exc})") from exc
        try:
            return cls.from_dict(d)
        except CameraModelError as exc:
            raise CameraModelError(f"{path}: {exc}") from None

    # --- MuJoCo -------------------------------------------------------------------------
    @classmethod
    def from_mujoco(cls, model, data, camera_name: str, width: int, height: int) -> "CameraModel":
        """The exact pinhole model of a MuJoCo camera rendered at width x height [px].

        MuJoCo's camera looks along its -z axis with y up (columns of ``data.cam_xmat``);
        OpenCV's along +z with y down, so R = diag(1, -1, -1) cam_xmat^T and
        t = -R cam_xpos. Square pixels, f = (height / 2) / tan(fovy / 2), principal point
        at the image centre ((width - 1) / 2, (height - 1) / 2 in OpenCV's pixel-centre
        convention), no distortion. Uses the camera pose in ``data`` (run mj_forward or
        mj_kinematics after moving it); the world frame is taken as the base frame.
        """
        import mujoco

        cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera_name)
        if cid < 0:
            cams = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam)]
            raise ValueError(f"no camera {camera_name!r} in the model; cameras: {cams or 'none'}")
        if int(model.cam_projection[cid]) != int(mujoco.mjtProjection.mjPROJ_PERSPECTIVE):
            raise ValueError(f"camera {camera_name!r} is orthographic: no pinhole model")
        if np.any(model.cam_sensorsize[cid] > 0):
            raise ValueError(f"camera {camera_name!r} is defined by sensorsize/focal: only fovy cameras are "
                             "supported")
        width, height = int(width), int(height)
        if width < 1 or height < 1:
            raise ValueError(f"width and height must be >= 1, got {width}x{height}")
        f = 0.5 * height / math.tan(0.5 * math.radians(float(model.cam_fovy[cid])))
        K = np.array([[f, 0.0, 0.5 * (width - 1)], [0.0, f, 0.5 * (height - 1)], [0.0, 0.0, 1.0]])
        xmat = np.asarray(data.cam_xmat[cid], dtype=float).reshape(3, 3)
        R = np.diag([1.0, -1.0, -1.0]) @ xmat.T
        # re-orthonormalize (cam_xmat is float64 but may carry 1e-16 noise)
        u, _, vt = np.linalg.svd(R)
        R = u @ vt
        t = -R @ np.asarray(data.cam_xpos[cid], dtype=float)
        return cls(K=K, dist=np.zeros(5), R=R, t=t, width=width, height=height)


# --- triangulation --------------------------------------------------------------------------
def triangulate(models: Sequence[CameraModel], uvs) -> tuple[np.ndarray, np.ndarray]:
    """The base-frame point [m] seen at pixel uvs[i] by camera models[i], two cameras.

    The pixels are undistorted into each camera's ideal pinhole, triangulated linearly with
    ``cv2.triangulatePoints(P_0, P_1, ...)`` (DLT) and the result reprojected through each
    full model. Returns (xyz (3,) [m], reprojection_px (2,): distance between the measured
    and reprojected pixel in each view [px]).
    """
    if len(models) != 2:
        raise ValueError(f"triangulate takes two camera models, got {len(models)}")
    uv = np.asarray(uvs, dtype=float)
    if uv.shape != (2, 2) or not np.all(np.isfinite(uv)):
        raise ValueError(f"uvs must be two finite pixel pairs, shape (2, 2), got {uv.shape}")
    und = [m.undistort(uv[i:i + 1]) for i, m in enumerate(models)]
    X = cv2.triangulatePoints(models[0].P, models[1].P, und[0].T, und[1].T)[:, 0]
    if abs(X[3]) < 1e-12:
        xyz = np.full(3, np.nan)
        return xyz, np.full(2, np.inf)
    xyz = X[:3] / X[3]
    reproj = np.array([float(np.linalg.norm(m.project(xyz[None])[0] - uv[i])) for i, m in enumerate(models)])
    return xyz, reproj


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
