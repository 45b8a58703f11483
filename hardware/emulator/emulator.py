"""The emulated robot (``Emulator``): the twin behind an emulated Dynamixel bus (servos and the
load-cell board on a pseudo-terminal) and two virtual cameras, with injected faults
(``Fault``). ``python -m hardware.emulator`` runs one from the command line.

Faults (``--fault``, repeatable; END optional = to the end). START and END are simulated
seconds on the run's clock, not from the emulator's start: from the moment a run turns a
servo's torque on (``hardware.run`` does so just before its first cycle, so they are the
``t_s`` of its log, to within a physics step) until the next run's first PING (when it
opens the port). Before that no fault acts, and every run starts the clock again:

    drop:RATE@START[-END]          withhold that fraction of the bus's answers
    corrupt:RATE@START[-END]       flip one byte of that fraction of the answers
    latency:MS@START[-END]         answer MS milliseconds late (wall clock, as a USB adapter's
                                   latency timer; past the host's 34 ms timeout: lost)
    stale@START[-END]              the load-cell board flags its sample stale
    freeze@START[-END]             the board's sample and sequence number stop (no flag)
    camera:NAME@START[-END]        camera NAME (cam_xz, cam_yz) sends no frames
    overtension:TENDON:N@START[-END]  pull N newtons more into tendon TENDON (1-6)
"""

from __future__ import annotations

import json
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

from ..config import RigConfig
from .physics import EmulatorConfig, RobotBody

FAULTS = __doc__[__doc__.index("Faults (``--fault``"):]  # the specification ``Fault.parse`` reads, for --help

CAMERAS = ("cam_xz", "cam_yz")


@dataclass(frozen=True)
class Fault:
    """One fault over [start_s, end_s) of simulated time on ``clock``: "run" (the run's clock,
    ``RobotBody.run_time_s``: what ``parse`` and ``--fault`` give) or "emulator" (the twin's
    own time, ``body.twin.time_s``: for a test that injects a fault "now" into a running run)."""

    kind: str
    args: tuple
    start_s: float
    end_s: float
    clock: str = "emulator"

    def __post_init__(self):
        if self.clock not in ("run", "emulator"):
            raise ValueError(f"fault clock must be 'run' or 'emulator', got {self.clock!r}")

    @classmethod
    def parse(cls, spec: str) -> "Fault":
        """'KIND[:ARG...]@START[-END]' (``FAULTS``, the module docstring), on the run's clock."""
        head, at, when = spec.partition("@")
        if not at:
            raise ValueError(f"fault {spec!r}: needs @START[-END] (simulated seconds of the run)")
        kind, *args = head.split(":")
        start, dash, end = when.partition("-")
        try:
            t0, t1 = float(start), (float(end) if dash else float("inf"))
        except ValueError:
            raise ValueError(f"fault {spec!r}: START and END must be numbers of seconds") from None
        if not (0 <= t0 < t1):
            raise ValueError(f"fault {spec!r}: needs 0 <= START < END")
        need = {"drop": 1, "corrupt": 1, "latency": 1, "stale": 0, "freeze": 0, "camera": 1, "overtension": 2}
        if kind not in need:
            raise ValueError(f"fault {spec!r}: unknown kind {kind!r}; kinds: {', '.join(need)}")
        if len(args) != need[kind]:
            raise ValueError(f"fault {spec!r}: {kind} takes {need[kind]} argument(s), got {len(args)}")
        try:
            if kind in ("drop", "corrupt"):
                args = (float(args[0]),)
                if not 0 <= args[0] <= 1:
                    raise ValueError
            elif kind == "latency":
                args = (float(args[0]),)
                if not 0 <= args[0] < float("inf"):
                    raise ValueError
            elif kind == "overtension":
                args = (int(args[0]), float(args[1]))
                if not (1 <= args[0] <= 6 and args[1] >= 0):
                    raise ValueError
            elif kind == "camera" and args[0] not in CAMERAS:
                raise ValueError
        except ValueError:
            raise ValueError(f"fault {spec!r}: bad argument(s) {args}") from None
        return cls(kind, tuple(args), t0, t1, clock="run")


class Emulator:
    """The emulated robot: devices on an ``EmulatedBus``, the ``RobotBody`` physics thread and
    (unless ``cameras=False``) two virtual cameras behind an ``MJPEGServer``."""

    def __init__(self, rig: RigConfig, cfg: EmulatorConfig, *, faults=(), cameras: bool = True,
                 out: str | Path = "runs/emulator"):
        from .bus import EmulatedBus
        from .devices import AX12A, LoadCellBoardDevice

        self.rig, self.cfg = rig, cfg
        self.lock = threading.RLock()
        self.servos = [AX12A(i, lock=self.lock) for i in rig.servos.ids]
        self.board = LoadCellBoardDevice(rig.board_id, lock=self.lock)
        self.bus = EmulatedBus({d.id: d for d in [*self.servos, self.board]}, lock=self.lock, baud=rig.baud,
                               seed=cfg.seed)
        self.server = None
        video = None
        if cameras:
            from .video import MJPEGServer, VirtualCameras

            self.server = MJPEGServer(CAMERAS)
            w, h = cfg.camera_width, cfg.camera_height

            def video(twin):
                import mujoco

                cams = VirtualCameras(twin, CAMERAS, w, h)
                # the tendons (90 capsules) cost a third of the render time and the tracker
                # needs only the marker
                cams.option.flags[mujoco.mjtVisFlag.mjVIS_TENDON] = False
                return cams

        self.body = RobotBody(rig, cfg, self.servos, self.board, self.lock, video=video, server=self.server)
        self.faults = [f if isinstance(f, Fault) else Fault.parse(f) for f in faults]
        self.body.schedule = self._apply_faults
        self.bus.on_ping = lambda device_id: self.body.end_run()  # a host opens the port: a new run
        self.out = Path(out)
        self.info: dict = {}

    def _apply_faults(self, body, t: float) -> None:
        drop = corrupt = latency_ms = 0.0
        stale = freeze = False
        dropout: set = set()
        over = body.faults.over_tension_n * 0.0
        t_run = body.run_time_s
        for f in self.faults:
            t_f = t if f.clock == "emulator" else t_run
            if t_f is None or not f.start_s <= t_f < f.end_s:
                continue
            if f.kind == "drop":
                drop = max(drop, f.args[0])
            elif f.kind == "corrupt":
                corrupt = max(corrupt, f.args[0])
            elif f.kind == "latency":
                latency_ms = max(latency_ms, f.args[0])
            elif f.kind == "stale":
                stale = True
            elif f.kind == "freeze":
                freeze = True
            elif f.kind == "camera":
                dropout.add(f.args[0])
            elif f.kind == "overtension":
                over[f.args[0] - 1] += f.args[1]
        self.bus.drop_rate, self.bus.corrupt_rate, self.bus.latency_s = drop, corrupt, latency_ms * 1e-3
        with self.lock:
            self.board.stale, self.board.freeze = stale, freeze
        body.faults.camera_dropout = dropout
        body.faults.over_tension_n = over

    def camera_models(self) -> list[Path]:
        """Write the virtual cameras' exact calibration files (what a checkerboard calibration
        of a perfect camera gives) and return their paths; the cameras must be running."""
        self.out.mkdir(parents=True, exist_ok=True)
        models = self.body.camera_pinholes
        return [models[name].save(self.out / f"{name}.json", info={"source": "hardware.emulator"})
                for name in CAMERAS]

    def start(self, duration_s: float | None = None) -> dict:
        self.body.settle_slack(0.5)
        self.body.start_cameras()  # before the bus goes live: see _RenderThread.start
        port = self.bus.start()
        info = {"port": port, "time_scale": self.cfg.time_scale, "robot": self.body.robot.name}
        if self.server is not None:
            self.server.start()
            info["cameras"] = [self.server.url(n) for n in CAMERAS]
            info["camera_models"] = [str(p) for p in self.camera_models()]
        self.body.start(duration_s)
        cams = (f" --cameras {','.join(info['cameras'])} --camera-models {','.join(info['camera_models'])}"
                if "cameras" in info else "")
        # the interpreter of this process: the project's environment (a bare ``python`` may not be)
        info["run_command"] = (f"{sys.executable} -m hardware.run --port {port}{cams} "
                               f"--time-scale {self.cfg.time_scale:g} --trajectory eq17 --controller drl "
                               f"--out {self.out.parent / 'hardware'}")
        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / "emulator.json").write_text(json.dumps(info, indent=2))
        self.info = info
        return info

    def alive(self) -> bool:
        return self.body.alive()

    @property
    def error(self) -> BaseException | None:
        """What stopped the physics or the cameras, if anything did."""
        return self.body.error or self.body.camera_error

    def stop(self) -> None:
        self.body.stop()
        self.bus.stop()
        if self.server is not None:
            self.server.stop()

    def __enter__(self) -> "Emulator":
        return self

    def __exit__(self, *exc) -> bool:
        self.stop()
        return False
