"""Capture from the rig's tip cameras: a V4L2 device or an MJPEG stream (the emulator's)
read through OpenCV.

    with Camera(CameraConfig("/dev/video0")) as cam:
        frame = cam.read(timeout_s=1.0)   # Frame: image (h, w, 3) uint8 BGR, t_s, seq; or None

``Camera`` runs one background thread per camera that keeps grabbing and holds only the
latest frame, so a reader never gets a frame that waited in a driver queue; each frame is
stamped with ``time.monotonic()`` at its arrival and a sequence number.
"""

from __future__ import annotations

import math
import re
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

__all__ = ["CameraError", "CameraConfig", "Frame", "Camera"]

_URL = re.compile(r"^[a-z][a-z0-9+.-]*://", re.IGNORECASE)


class CameraError(RuntimeError):
    """A camera could not be opened or stopped delivering; the message names the source and
    what to check."""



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
