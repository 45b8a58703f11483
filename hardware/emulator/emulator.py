"""The emulated robot (``Emulator``): the twin behind an emulated Dynamixel bus (servos and the
load-cell board on a pseudo-terminal) and two virtual cameras, with injected faults
(``Fault``). ``python -m hardware.emulator`` runs one from the command line.

Time scale. At start-up the emulator measures what one simulated second costs this machine
(``Emulator.measure``, ``MachineCost``): its physics (1 / timestep steps of ``RobotBody.step``,
timed over the 0.5 s that let the arm settle) and its cameras (camera_fps frames, both views
rendered and JPEG-encoded, timed over 4 frames in the camera thread; the largest share, about
1 s of a 1.2 s total), both in CPU seconds, the bus transactions of a second of
``hardware.run``'s cycle (a load-cell sample read every period, the six servo positions every
outer period, timed through the pseudo-terminal) in wall seconds, and how many cores are
free (the CPUs this process may use less the load average). ``needed_time_scale`` turns that
into the slowest time scale this machine keeps with a margin, rounded up to 0.5;
``python -m hardware.emulator`` runs at it (and prints it in the hardware.run command) when
the config's time scale is smaller, and keeps an explicit ``--time-scale``, with a warning
when that is below it.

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
import math
import os
import sys
import threading
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from tdcr_twin.rig.config import RigConfig
from .physics import EmulatorConfig, RobotBody

FAULTS = __doc__[__doc__.index("Faults (``--fault``"):]  # the specification ``Fault.parse`` reads, for --help

CAMERAS = ("cam_xz", "cam_yz")

# The whole emulated run's CPU seconds per second of the measured load (MachineCost.load_s):
# the emulator's other work (the MJPEG streams, its threads' switching) and the controller's
# process (hardware.run decodes and tracks both streams and runs the cycle) come on top.
# Measured on a 2-core machine at time scale 3, December 2026: quiet, the emulator took 1.25
# and hardware.run 0.65 CPU s per robot s against a load of about 1.2 s (ratio 1.6); with two
# other busy processes, 1.59 and 0.82 against 1.68 s (physics 0.20, cameras 1.35, bus 0.13;
# ratio 1.4).
RUN_PER_LOAD = 1.5
# The share of the free cores' time the run may take: the cycle must start on time, and near
# full load the load-cell period's deadlines are missed. Measured on the same machine, quiet
# (1.5 free cores): at time scale 1 (the run needing 127 % of them) 24 % of the track cycles
# started late and the pre-roll timed out, at 2 (63 %) 0.2 %, at 3 (42 %) 0-0.5 %; busy
# (two other processes at full load, counted as the 1 free core the floor leaves): at 3
# (80 %) 2.6 %, close to hardware.run's 5 % limit.
MAX_BUSY = 0.6
TIME_SCALE_STEP = 0.5  # suggested time scales are rounded up to a multiple of this


@dataclass(frozen=True)
class MachineCost:
    """What one simulated second of an emulated run costs this machine [s], measured at
    start-up (``Emulator.measure``; the module docstring), and its free cores.

    physics_s: CPU seconds of 1 / timestep steps of ``RobotBody.step`` (the twin, the servo
        models, the registers); cameras_s: CPU seconds of camera_fps frames, every view
        rendered and JPEG-encoded (0 without cameras); bus_s: wall seconds of the answered
        reads of one second of hardware.run's cycle (a load-cell sample every inner period,
        six servo positions every outer one) at the measured round trip through the
        pseudo-terminal, without the return delay the run sets to 0 (the sync-writes are not
        answered: not counted); free_cores: the CPUs this process may use less the 1-minute
        load average, between 1 and their number.
    """

    physics_s: float
    cameras_s: float
    bus_s: float
    free_cores: float

    @property
    def load_s(self) -> float:
        """physics_s + cameras_s + bus_s: the measured seconds per simulated second."""
        return self.physics_s + self.cameras_s + self.bus_s


def needed_time_scale(load_s: float, free_cores: float) -> float:
    """The slowest time scale [wall s per robot s] at which this machine keeps an emulated run,
    with a margin, rounded up to a multiple of ``TIME_SCALE_STEP`` (at least one step)::

        need = RUN_PER_LOAD * load_s / (MAX_BUSY * free_cores)

    load_s: the measured seconds per simulated second (``MachineCost.load_s``);
    free_cores: the cores the run may use (``MachineCost.free_cores``). Non-decreasing in
    ``load_s``, non-increasing in ``free_cores``."""
    if not (math.isfinite(load_s) and load_s >= 0):
        raise ValueError(f"load_s must be a finite number of seconds >= 0, got {load_s!r}")
    if not (math.isfinite(free_cores) and free_cores > 0):
        raise ValueError(f"free_cores must be a finite number > 0, got {free_cores!r}")
    need = RUN_PER_LOAD * load_s / (MAX_BUSY * free_cores)
    steps = math.ceil(need / TIME_SCALE_STEP - 1e-9)  # 2.0000000001 is 2, not 2.5
    return max(1, steps) * TIME_SCALE_STEP


def suggest_time_scale(load_s: float, free_cores: float, requested: float, *, explicit: bool = False) -> float:
    """The time scale to run at: ``requested`` when ``explicit`` (the user's --time-scale),
    otherwise the larger of ``requested`` (the config's) and ``needed_time_scale(load_s,
    free_cores)``. Never below ``requested``; non-decreasing in ``load_s``."""
    if not (math.isfinite(requested) and requested > 0):
        raise ValueError(f"requested time scale must be a finite number > 0, got {requested!r}")
    need = needed_time_scale(load_s, free_cores)
    return float(requested) if explicit else max(float(requested), need)


def free_cores() -> float:
    """The CPUs this process may use less the 1-minute load average, between 1 and their number."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    try:
        others = os.getloadavg()[0]
    except OSError:  # no load average on this system: count every core as free
        others = 0.0
    return float(min(cores, max(1.0, cores - others)))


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
    (unless ``cameras=False``) two virtual cameras behind an ``MJPEGServer``.

    ``start`` measures what the machine keeps (``measure``, the module docstring): with
    ``choose_time_scale`` (``python -m hardware.emulator`` without --time-scale) it runs at
    ``suggest_time_scale`` of the config's time scale, else at the config's, and ``info``
    holds the measurement and the needed time scale either way."""

    def __init__(self, rig: RigConfig, cfg: EmulatorConfig, *, faults=(), cameras: bool = True,
                 out: str | Path = "runs/emulator", choose_time_scale: bool = False):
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
        self.choose_time_scale = bool(choose_time_scale)
        self.requested_time_scale = cfg.time_scale
        self.cost: MachineCost | None = None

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

    def measure(self, physics_s: float) -> MachineCost:
        """What a simulated second costs (``MachineCost``): ``physics_s`` as timed by
        ``RobotBody.settle_slack``, the cameras' frame time (``RobotBody.frame_cost_s``) at
        camera_fps, and the bus's round trips (``EmulatedBus.round_trip_s``, the bus started,
        no host on it yet) at the reads of a second of hardware.run's cycle."""
        from tdcr_twin.rig.ax12a import ADDR_PRESENT_POSITION
        from ..bus import protocol
        from ..bus.loadcells import ADDR_SAMPLE, SAMPLE_LENGTH

        frame = self.body.frame_cost_s
        cameras_s = self.cfg.camera_fps * frame if frame is not None else 0.0
        inner = self.rig.inner
        reads_per_s = {  # (packet, answer bytes, device): reads per simulated second
            (protocol.read_packet(self.board.id, ADDR_SAMPLE, SAMPLE_LENGTH), 6 + SAMPLE_LENGTH, self.board):
                1.0 / inner.period_s,
            (protocol.read_packet(self.servos[0].id, ADDR_PRESENT_POSITION, 2), 8, self.servos[0]):
                len(self.servos) / inner.period_s,  # at most once an inner period (a controller's period)
        }
        bus_s = 0.0
        for (packet, answer, device), rate in reads_per_s.items():
            rtt = self.bus.round_trip_s(packet, answer)
            if rtt is not None:  # unanswered (a fault): not measured
                bus_s += rate * max(0.0, rtt - device.return_delay_s)
        return MachineCost(physics_s=physics_s, cameras_s=cameras_s, bus_s=bus_s, free_cores=free_cores())

    def start(self, duration_s: float | None = None) -> dict:
        physics_s = self.body.settle_slack(0.5)
        self.body.start_cameras()  # before the bus goes live: see _RenderThread.start
        port = self.bus.start()
        cost = self.cost = self.measure(physics_s)
        need = needed_time_scale(cost.load_s, cost.free_cores)
        scale = suggest_time_scale(cost.load_s, cost.free_cores, self.requested_time_scale,
                                   explicit=not self.choose_time_scale)
        if scale != self.cfg.time_scale:  # before the physics thread reads it
            self.cfg = self.body.cfg = replace(self.cfg, time_scale=scale)
        info = {"port": port, "out": str(self.out), "time_scale": self.cfg.time_scale, "robot": self.body.robot.name,
                "requested_time_scale": self.requested_time_scale, "needed_time_scale": need,
                "measured": {**asdict(cost), "load_s": cost.load_s}}
        if self.server is not None:
            self.server.start()
            info["cameras"] = [self.server.url(n) for n in CAMERAS]
            info["camera_models"] = [str(p) for p in self.camera_models()]
        self.body.start(duration_s)
        cams = (f" --cameras {','.join(info['cameras'])} --camera-models {','.join(info['camera_models'])}"
                if "cameras" in info else "")
        # the interpreter of this process: the project's environment (a bare ``python`` may not be)
        # (hardware.run --emulator reads the port, cameras and time scale from emulator.json;
        # the explicit form, for a run from another machine or folder, is in "run_command_explicit")
        info["run_command"] = (f"{sys.executable} -m hardware.run --emulator {self.out} --trajectory eq17 "
                               f"--controller drl --out {self.out.parent / 'hardware'}")
        info["run_command_explicit"] = (f"{sys.executable} -m hardware.run --port {port}{cams} "
                                        f"--time-scale {self.cfg.time_scale:g} --trajectory eq17 --controller drl "
                                        f"--out {self.out.parent / 'hardware'}")
        info["pid"], info["running"] = os.getpid(), True
        self.out.mkdir(parents=True, exist_ok=True)
        self._write_info(info)
        self.info = info
        return info

    def alive(self) -> bool:
        return self.body.alive()

    @property
    def error(self) -> BaseException | None:
        """What stopped the physics or the cameras, if anything did."""
        return self.body.error or self.body.camera_error

    def _write_info(self, info: dict) -> None:
        (self.out / "emulator.json").write_text(json.dumps(info, indent=2))

    def stop(self) -> None:
        if self.info.get("running"):  # hardware.run --emulator refuses it now
            self.info = {**self.info, "running": False}
            try:  # unless a later emulator has written its own there since
                mine = json.loads((self.out / "emulator.json").read_text()).get("port") == self.info["port"]
            except (OSError, ValueError):
                mine = False
            if mine:
                self._write_info(self.info)
        self.body.stop()
        self.bus.stop()
        if self.server is not None:
            self.server.stop()

    def __enter__(self) -> "Emulator":
        return self

    def __exit__(self, *exc) -> bool:
        self.stop()
        return False
