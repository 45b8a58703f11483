"""One robot on the wire: the servo bus, the load-cell board and the two cameras, opened
together, checked, and closed with the torque off whatever happened.

    with Rig(cfg, port="/dev/ttyUSB0", cameras=("/dev/video0", "/dev/video2"),
             camera_models=("cam_xz.json", "cam_yz.json")) as rig:
        sample = rig.read_board()
        ...

``close`` (also on any exception inside the ``with``) turns the torque off on every servo
(broadcast, then each one checked) and closes the port and the cameras; it never raises
before all of that was tried.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from .bus.loadcells import Calibration, LoadCellBoard
from .bus.servos import BusError, ServoBus
from tdcr_twin.rig.config import RigConfig
from .vision import Camera, CameraConfig, CameraModel, MarkerConfig, StereoTracker

__all__ = ["Rig", "RigError", "TipThread"]


class RigError(RuntimeError):
    """The rig is not as the rig file says (a device missing, a wrong model number)."""


class TipThread:
    """Reads the stereo tracker continuously in its own thread and keeps the latest reading,
    so that the control loop never waits for a camera."""

    def __init__(self, tracker: StereoTracker):
        self.tracker = tracker
        self.latest = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="tip-tracker", daemon=True)
        self.error: BaseException | None = None

    def start(self) -> "TipThread":
        self._thread.start()
        return self

    def _loop(self) -> None:
        try:
            while not self._stop.is_set():
                self.latest = self.tracker.read()
        except BaseException as exc:  # noqa: BLE001 - surfaced by the control loop
            self.error = exc

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2)


class Rig:
    """cfg: the rig file; port: the serial device; cameras: two camera sources (device
    index, /dev/video path or URL); camera_models: their calibration files (CameraModel
    JSON); calibration: an optional load-cell calibration file; time_scale: wall seconds per
    robot second (an emulator slower than real time), which stretches the camera timeouts."""

    AX12A_MODEL = 12

    def __init__(self, cfg: RigConfig, *, port: str, cameras, camera_models, calibration=None,
                 time_scale: float = 1.0):
        if len(cameras) != 2 or len(camera_models) != 2:
            raise ValueError("a rig has two cameras: give two sources and two camera-model files")
        self.cfg = cfg
        self.port = port
        self.sources = tuple(cameras)
        self.models = tuple(CameraModel.load(p) for p in camera_models)
        self.calibration = Calibration.load(calibration) if calibration else None
        self.bus: ServoBus | None = None
        self.board: LoadCellBoard | None = None
        self.cameras: list = []
        self.tip: TipThread | None = None
        self.torque_off_ok: bool | None = None
        self.time_scale = float(time_scale)

    # --- open / close ------------------------------------------------------------------------
    def open(self) -> "Rig":
        s = self.cfg.servos
        self.bus = ServoBus(self.port, baud=self.cfg.baud, servo_ids=s.ids,
                            error_threshold=self.cfg.safety.serial_error_threshold)
        self.bus.open()
        found, missing = {}, []
        for i in (*s.ids, self.cfg.board_id):
            try:
                found[i] = self.bus.ping(i)
            except BusError:
                missing.append(i)
        if missing:
            raise RigError(f"no answer on {self.port} from device ID(s) {missing} (servos {list(s.ids)}, "
                           f"load-cell board {self.cfg.board_id}): check power, wiring, IDs and baud rate")
        wrong = {i: found[i] for i in s.ids if found[i] != self.AX12A_MODEL}
        if wrong:
            raise RigError(f"servo model numbers {wrong} are not AX-12A ({self.AX12A_MODEL})")
        self.bus.configure(return_delay=0, angle_limits=(s.min_ticks, s.max_ticks), torque_limit=s.torque_limit,
                           compliance_margin=s.compliance_margin, compliance_slope=s.compliance_slope,
                           moving_speed=s.moving_speed)
        self.board = LoadCellBoard(self.bus, board_id=self.cfg.board_id, calibration=self.calibration)
        try:
            self.board.check()
        except ConnectionError as exc:
            raise RigError(str(exc)) from None
        self.board.set_return_delay(0)
        c = self.cfg.cameras
        self.cameras = [Camera(CameraConfig(source=src, width=c.width, height=c.height, fps=c.fps))
                        for src in self.sources]
        marker = MarkerConfig(hsv_low=tuple(c.hsv_low), hsv_high=tuple(c.hsv_high))
        tracker = StereoTracker(self.cameras, self.models, marker, max_reprojection_px=c.max_reprojection_px,
                                max_age_s=0.25 * self.time_scale, max_skew_s=0.05 * self.time_scale,
                                timeout_s=0.5 * self.time_scale)
        self.tip = TipThread(tracker).start()
        return self

    def close(self) -> None:
        """Torque off on every servo, then port and cameras closed; never raises."""
        if self.bus is not None:
            try:
                self.torque_off_ok = all(self.bus.torque_off_all(raise_on_failure=False).values())
            except Exception:  # noqa: BLE001 - closing must go on
                self.torque_off_ok = False
            try:
                self.bus.close()
            except Exception:  # noqa: BLE001
                pass
            self.bus = None
        if self.tip is not None:
            self.tip.stop()
            self.tip = None
        for cam in self.cameras:
            try:
                cam.close()
            except Exception:  # noqa: BLE001
                pass
        self.cameras = []

    def __enter__(self) -> "Rig":
        try:
            return self.open()
        except BaseException:
            self.close()
            raise

    def __exit__(self, *exc) -> bool:
        self.close()
        return False

    # --- I/O -----------------------------------------------------------------------------
    def read_board(self):
        """The latest load-cell sample, or None when the read failed twice (the bus counts
        it and raises BusError past its threshold)."""
        return self.board.read()

    def read_servos(self, last=None, *, with_missing: bool = False):
        """Present positions (6,) [ticks]; a servo that failed twice keeps ``last``'s value
        (without ``last`` that is an error). With ``with_missing``: (positions, missing mask)."""
        pos = self.bus.read_positions()
        bad = ~np.isfinite(pos)
        if np.any(bad):
            if last is None:
                raise BusError(f"{self.port}: no present position from servo(s) "
                               f"{[self.cfg.servos.ids[i] for i in np.flatnonzero(bad)]}",
                               device_id=self.cfg.servos.ids[int(np.flatnonzero(bad)[0])], address=36,
                               failures=self.bus.recent_failures)
            pos = np.where(bad, last, pos)
        pos = pos.astype(int)
        return (pos, bad) if with_missing else pos

    def latest_tip(self):
        if self.tip.error is not None:
            raise RuntimeError(f"the camera thread failed: {self.tip.error!r}") from self.tip.error
        return self.tip.latest

    def write_goals(self, ticks) -> None:
        self.bus.write_goals([int(t) for t in ticks])

    def torque(self, on: bool) -> None:
        self.bus.torque(on)

    def wait_for_tip(self, timeout_s: float):
        """The first valid camera tip, or the last reading when none came in time."""
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            r = self.latest_tip()
            if r is not None and r.valid:
                return r
            time.sleep(0.01)
        return self.latest_tip()
