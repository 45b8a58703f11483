"""The emulated robot's body: the MuJoCo twin driven by servo models through series springs,
load cells on the tendons, and the physics thread that keeps the devices' registers in step.

Servo model (AX-12A, per tendon), every physics step dt:

- torque on: the output angle moves towards the goal position at the servo's speed (the
  moving-speed register, 0 = the no-load maximum 114 rpm) and stops inside the compliance
  margin; it cannot wind further against more than its stall torque (1.5 N m);
- torque off: the shaft is free; the tendon unwinds the pulley until it goes slack;
- backlash: the pulley follows the output shaft with a dead band ``backlash_rad``;
- the present-position register is the shaft angle in ticks (0.29 degree resolution), the
  present load its torque as a fraction of stall torque with the direction bit.

The pulley winds the tendon's series spring (``Twin.use_series_actuators``): rest length
L_rest = L_straight - r (phi - phi_zero) with phi the pulley angle, so tension is physical.
Load cells read that tension plus Gaussian noise and a slow drift; raw counts are
``offset + gain T``; the range is the load cell's (294 N) and a reading beyond it saturates.
Fault switches (``Faults``) change behaviour while it runs.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from tdcr_twin.rig.ax12a import STALL_TORQUE_NM as AX12A_STALL_TORQUE_NM
from tdcr_twin.rig.ax12a import TICKS_MAX, TICKS_PER_RAD, moving_speed_rad_s, position_loop_move
from tdcr_twin.rig.config import RigConfig, read_toml

__all__ = ["EmulatorConfig", "Faults", "RobotBody"]

DEFAULT_EMULATOR = Path(__file__).resolve().parents[2] / "configs" / "emulator.toml"


@dataclass(frozen=True)
class EmulatorConfig:
    """The robot the emulator pretends to be, where it differs from the rig file's nominal
    numbers (the controller does not see these: they are the real robot's unknowns).

    damping_scale, stiffness_scale: on the twin's joint damping and bending stiffness;
    tendon_friction_n: Coulomb friction of every tendon [N]; backlash_rad: pulley dead band;
    zero_tick_error: the true taut-straight positions minus the rig file's [ticks];
    series_stiffness_n_m: the true series stiffness (0: the rig file's);
    loadcell_noise_n: standard deviation [N]; loadcell_drift_n_s: drift rate [N/s];
    loadcell_counts_per_n, loadcell_offset_counts: the cells' raw scale and zero;
    camera_fps, camera_width, camera_height: the virtual cameras;
    timestep_s: physics timestep; time_scale: wall seconds per simulated second (> 1: the
    emulator runs slower than real time and says so); seed: every random draw.
    """

    damping_scale: float = 1.5
    stiffness_scale: float = 1.0
    tendon_friction_n: float = 0.5
    backlash_rad: float = 0.003
    zero_tick_error: int = 0
    series_stiffness_n_m: float = 0.0
    loadcell_noise_n: float = 0.05
    loadcell_drift_n_s: float = 0.002
    loadcell_counts_per_n: float = 1000.0
    loadcell_offset_counts: int = 8000
    camera_fps: float = 30.0
    camera_width: int = 640
    camera_height: int = 480
    timestep_s: float = 0.005
    time_scale: float = 1.0
    seed: int = 0

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if not np.isfinite(v):
                raise ValueError(f"emulator {f.name} must be finite, got {v!r}")
        positive = ("damping_scale", "stiffness_scale", "loadcell_counts_per_n", "camera_fps", "timestep_s",
                    "time_scale", "camera_width", "camera_height")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"emulator {name} must be > 0, got {getattr(self, name)!r}")
        for name in ("tendon_friction_n", "backlash_rad", "series_stiffness_n_m", "loadcell_noise_n"):
            if getattr(self, name) < 0:
                raise ValueError(f"emulator {name} must be >= 0, got {getattr(self, name)!r}")

    @classmethod
    def load(cls, path: str | Path = DEFAULT_EMULATOR, **overrides) -> "EmulatorConfig":
        path = Path(path)
        data = read_toml(path, "emulator file")
        names = {f.name: f.type for f in fields(cls)}
        for key in data:
            if key not in names:
                raise ValueError(f"{path}: unknown key {key!r} (allowed: {', '.join(names)})")
        data = {**data, **{k: v for k, v in overrides.items() if v is not None}}
        return cls(**{k: (float(v) if names[k] == "float" else v) for k, v in data.items()})


@dataclass
class Faults:
    """Fault switches, changed while the emulator runs (the physics thread reads them).

    over_tension_n: extra tension pulled into each tendon (n,) [N], as if the tendon snagged;
    camera_dropout: names of the virtual cameras that stop sending frames.
    The bus's packet faults (drop_rate, corrupt_rate) and the board's stale and freeze
    switches live on the bus and the board device.
    """

    over_tension_n: np.ndarray = field(default_factory=lambda: np.zeros(6))
    camera_dropout: set = field(default_factory=set)


class RobotBody:
    """The twin, six servo models and the load cells, stepped by ``run`` in a thread.

    servos: the six emulated AX-12A devices in tendon order; board: the emulated load-cell
    board; lock: the RLock the bus holds while it touches registers; video: optional
    ``video(twin)`` that builds the virtual cameras (an object with ``render() -> {name:
    image}`` and ``close()``), called in the physics thread because rendering must happen in
    the thread that owns the GL context and the twin; server: where frames are published
    (``publish(name, image)``, ``MJPEGServer``).
    """

    def __init__(self, rig: RigConfig, cfg: EmulatorConfig, servos, board, lock, *, video=None, server=None,
                 robot=None):
        from tdcr_twin.sim.model import ModelOptions
        from tdcr_twin.robot import load
        from tdcr_twin.sim.twin import Twin

        self.rig, self.cfg = rig, cfg
        self.robot = robot if robot is not None else load(rig.robot)
        self.twin = Twin(self.robot, ModelOptions(timestep_s=cfg.timestep_s))
        self.twin.set_parameters(damping_scale=cfg.damping_scale, stiffness_scale=cfg.stiffness_scale,
                                 tendon_friction_n=cfg.tendon_friction_n)
        self.k = cfg.series_stiffness_n_m or rig.inner.series_stiffness_n_m
        self.twin.use_series_actuators(self.k, damping_n_s_m=0.02 * self.k * cfg.timestep_s)
        self.servos, self.board, self.lock = list(servos), board, lock
        self.video_factory, self.server = video, server
        self._frames = _RenderThread(self, video, server) if video is not None else None
        self.faults = Faults(over_tension_n=np.zeros(self.twin.n_tendons))
        self.rng = np.random.default_rng(cfg.seed)
        self.r = rig.servos.pulley_radius_m
        n = self.twin.n_tendons
        self.straight_lengths = self.twin.tendon_lengths()
        self.zero_ticks = np.asarray(rig.servos.zero_ticks, float) + cfg.zero_tick_error
        # servo shaft angles [rad of the 0-300 degree range]; pulleys start where the tendons are just slack
        self.shaft = self.zero_ticks / TICKS_PER_RAD - 0.02
        self.pulley = self.shaft.copy()
        self.drift = np.zeros(n)
        self.tare_counts = np.full(n, float(cfg.loadcell_offset_counts))
        self.tension = np.zeros(n)
        self.steps = 0
        self.behind_s = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._next_frame_s = 0.0
        self.error: BaseException | None = None
        self.schedule = None  # schedule(body, t_s): fault injection, called every step
        self.run_start_s: float | None = None  # twin time when the latest run started (run_time_s)
        self._torque_on = False
        self._publish_registers()

    # --- one physics step ----------------------------------------------------------------
    def step(self) -> None:
        dt = self.cfg.timestep_s
        s = self.rig.servos
        with self.lock:
            torque = np.array([sv.torque_enabled() for sv in self.servos])
            goal = np.array([sv.goal_position() for sv in self.servos], float) / TICKS_PER_RAD
            speed_reg = np.array([sv.moving_speed() for sv in self.servos], float)
            margin = np.array([max(sv.compliance()[:2]) for sv in self.servos], float)
            torque_frac = np.array([sv.torque_limit() for sv in self.servos], float) / 1023.0
        if torque.any() and not self._torque_on:
            self.run_start_s = self.twin.time_s  # a run starts (run_time_s)
        self._torque_on = bool(torque.any())
        speed = moving_speed_rad_s(speed_reg)
        winding_sign = s.direction  # +1: increasing angle winds
        err = goal - self.shaft
        move = position_loop_move(err, margin / TICKS_PER_RAD, speed * dt)
        stalled = self.tension * self.r >= AX12A_STALL_TORQUE_NM * torque_frac  # the torque-limit register
        move = np.where(stalled & (np.sign(move) == winding_sign), 0.0, move)
        self.shaft = np.where(torque, self.shaft + move, self.shaft)
        # a free shaft: the tendon unwinds the pulley until it is slack
        slack_winding = (self.straight_lengths - self.twin.tendon_lengths()) / self.r
        free_slack = self.zero_ticks / TICKS_PER_RAD + winding_sign * slack_winding
        self.shaft = np.where(~torque & (winding_sign * (self.shaft - free_slack) > 0), free_slack, self.shaft)
        half = self.cfg.backlash_rad / 2
        self.pulley = np.clip(self.pulley, self.shaft - half, self.shaft + half)
        winding = winding_sign * (self.pulley - self.zero_ticks / TICKS_PER_RAD)
        rest = self.straight_lengths - self.r * winding - self.faults.over_tension_n / self.k
        self.twin.set_rest_lengths(np.maximum(rest, 1e-3))
        self.twin.step(1)
        self.tension = self.twin.tendon_tensions()
        self.steps += 1
        if self.schedule is not None:
            self.schedule(self, self.twin.time_s)
        self.drift += self.cfg.loadcell_drift_n_s * dt * self.rng.choice([-1.0, 1.0], size=self.drift.size)
        self._publish_registers()
        if self._frames is not None and self.twin.time_s >= self._next_frame_s - 1e-9:
            self._next_frame_s += 1.0 / self.cfg.camera_fps
            self._frames.request(self.twin.qpos, set(self.faults.camera_dropout))

    def _publish_registers(self) -> None:
        cfg = self.cfg
        measured = self.tension + self.drift + cfg.loadcell_noise_n * self.rng.standard_normal(self.tension.size)
        rng_n = self.robot.tendons.load_cell_range_n
        saturated = np.abs(measured) >= rng_n
        measured = np.clip(measured, -rng_n, rng_n)
        raw = np.round(cfg.loadcell_offset_counts + cfg.loadcell_counts_per_n * measured).astype(np.int64)
        ticks = np.clip(np.round(self.shaft * TICKS_PER_RAD), 0, TICKS_MAX).astype(int)
        load = np.clip(np.round(1023 * self.tension * self.r / AX12A_STALL_TORQUE_NM), 0, 1023).astype(int)
        over = np.zeros(self.tension.size, bool)  # the board applies its own threshold register
        t_us = int(round(self.twin.time_s * 1e6))
        with self.lock:
            mask = int(self.board.tare_requested())
            if mask:  # zero the requested cells at their present raw counts
                cells = np.array([(mask >> i) & 1 for i in range(raw.size)], bool)
                self.tare_counts = np.where(cells, raw.astype(float), self.tare_counts)
                self.board.clear_tare()
            board_n = (raw - self.tare_counts) / cfg.loadcell_counts_per_n
            # present load: bit 10 set = a CW load; the tendon loads the servo in its winding
            # direction, which is CCW (increasing ticks) for direction +1
            cw = 1024 if self.rig.servos.direction < 0 else 0
            for sv, tick, ld in zip(self.servos, ticks, load, strict=True):
                sv.set_state(int(tick), 0, int(ld) | (cw if ld else 0))
            self.board.set_sample(t_us, board_n, raw, saturated, over)
            self.board.tick(t_us)

    @property
    def run_time_s(self) -> float | None:
        """Simulated seconds since the latest run started, the clock of the ``--fault`` times:
        a run starts at the first physics step that sees a servo's torque on after every
        servo's was off or after a host pinged the devices (``end_run``); ``hardware.run``
        pings them when it opens the port and turns the torque on just before its first
        cycle, so this is its log's ``t_s`` to within a step. None before the first run and
        from a ping to the next start."""
        return None if self.run_start_s is None else self.twin.time_s - self.run_start_s

    def end_run(self) -> None:
        """A host is looking for its devices (a PING): the latest run is over, the next step
        with a servo's torque on starts the next one (even if a crashed host left it on)."""
        self.run_start_s = None
        self._torque_on = False

    # --- the thread ----------------------------------------------------------------------
    def settle_slack(self, seconds: float = 0.5) -> float:
        """Let the arm come to rest before the devices go live; returns what its physics cost:
        CPU seconds of this process per simulated second of its steps (``time.process_time``,
        which a busy machine stretches far less than the wall time; ``Emulator.measure``).
        Call it before the threads start, or their work counts too."""
        n = int(round(seconds / self.cfg.timestep_s))
        t0 = time.process_time()
        for _ in range(n):
            self.step()
        return (time.process_time() - t0) / (n * self.cfg.timestep_s) if n else float("nan")

    def run(self, duration_s: float | None = None) -> None:
        """Step in (scaled) real time until ``stop()`` or ``duration_s`` of simulated time."""
        scale = self.cfg.time_scale
        t_wall0, t_sim0 = time.monotonic(), self.twin.time_s
        try:
            while not self._stop.is_set():
                sim = self.twin.time_s - t_sim0
                if duration_s is not None and sim >= duration_s:
                    break
                lag = time.monotonic() - (t_wall0 + sim * scale)
                if lag < 0:
                    time.sleep(min(-lag, 0.05))
                    continue
                self.behind_s = max(self.behind_s, lag)
                self.step()
        except BaseException as exc:  # noqa: BLE001 - reported by the owner of the thread
            self.error = exc

    def start_cameras(self) -> None:
        """Start the camera thread (if any) and wait until it renders."""
        if self._frames is not None and not self._frames.ready.is_set():
            self._frames.start()

    def start(self, duration_s: float | None = None) -> None:
        self.start_cameras()
        self._thread = threading.Thread(target=self.run, args=(duration_s,), name="emulator-physics", daemon=True)
        self._thread.start()

    def alive(self) -> bool:
        """Whether the physics thread is running."""
        return self._thread is not None and self._thread.is_alive()

    @property
    def camera_pinholes(self) -> dict:
        """The rendered cameras' exact pinhole models (``CameraModel``) by name, once the
        camera thread renders (``start_cameras``)."""
        if self._frames is None:
            raise RuntimeError("this emulator runs without cameras")
        models = self._frames.models  # empty until the camera thread renders
        if not models:
            raise RuntimeError("the cameras are not rendering (RobotBody.start_cameras; camera_error)")
        return models

    @property
    def frame_cost_s(self) -> float | None:
        """CPU seconds one frame of the cameras takes (every view rendered and JPEG-encoded;
        the renderer's worker threads count), timed over a burst when the camera thread
        started (``start_cameras``); None without cameras or before they render."""
        return self._frames.frame_s if self._frames is not None else None

    @property
    def camera_error(self) -> BaseException | None:
        """What stopped the camera thread, if anything did."""
        return self._frames.error if self._frames is not None else None

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        if self._frames is not None:
            self._frames.stop()


class _RenderThread:
    """Renders the cameras in their own thread, from snapshots of the arm's joint positions,
    so that the physics (and with it the load-cell samples) never waits for a frame: a CPU
    renderer takes about 12 ms a view. MuJoCo releases the GIL while it renders. The thread
    owns its GL context and a second, render-only twin; a snapshot that arrives while a
    frame is being drawn replaces the waiting one (the newest state wins). Before it reports
    ready it times ``BURST_FRAMES`` frames as they are served (rendered and published, which
    JPEG-encodes them) in CPU seconds of the process (``time.process_time``: a CPU renderer
    draws with worker threads of its own, and the rest of the emulator waits meanwhile):
    ``frame_s``, the cameras' share of ``Emulator.measure``."""

    BURST_FRAMES = 4

    def __init__(self, body: RobotBody, factory, server):
        self.body, self.factory, self.server = body, factory, server
        self._cv = threading.Condition()
        self._pending = None
        self._stop = False
        self._thread = threading.Thread(target=self._loop, name="emulator-cameras", daemon=True)
        self.frames = 0
        self.error: BaseException | None = None
        self.ready = threading.Event()
        self.models: dict = {}  # {camera name: CameraModel}, set once the cameras exist
        self.frame_s: float | None = None  # CPU seconds per frame, timed at the start

    def start(self, timeout_s: float = 60.0) -> None:
        """Start the thread and wait until its cameras exist: building them (a scene model, a
        GL context) is Python-heavy for about a second, and the bus answers late meanwhile."""
        self._thread.start()
        if not self.ready.wait(timeout_s):
            raise RuntimeError(f"the virtual cameras were not ready within {timeout_s:g} s")
        if self.error is not None:
            raise RuntimeError(f"the virtual cameras failed: {self.error!r}") from self.error

    def request(self, qpos: np.ndarray, dropout: set) -> None:
        with self._cv:
            self._pending = (qpos, dropout)
            self._cv.notify()

    def _loop(self) -> None:
        from tdcr_twin.sim.model import ModelOptions
        from tdcr_twin.sim.twin import Twin

        cams = None
        try:
            view = Twin(self.body.robot, ModelOptions(timestep_s=self.body.cfg.timestep_s), scene=True)
            cams = self.factory(view)
            self.models = cams.models()  # the exact pinhole model of each rendered camera
            cams.render()  # the first frame compiles the renderer's shaders
            t0 = time.process_time()
            for _ in range(self.BURST_FRAMES):  # the arm at rest, served as the run's frames will be
                for name, image in cams.render().items():
                    self.server.publish(name, image)
            self.frame_s = (time.process_time() - t0) / self.BURST_FRAMES
            self.ready.set()
            while True:
                with self._cv:
                    while self._pending is None and not self._stop:
                        self._cv.wait(0.1)
                    if self._stop:
                        return
                    qpos, dropout = self._pending
                    self._pending = None
                view.show_pose(qpos)
                for name, image in cams.render().items():
                    if name not in dropout:
                        self.server.publish(name, image)
                self.frames += 1
        except BaseException as exc:  # noqa: BLE001 - reported by the emulator
            self.error = exc
        finally:
            self.ready.set()
            if cams is not None:
                cams.close()

    def stop(self) -> None:
        with self._cv:
            self._stop = True
            self._cv.notify()
        self._thread.join(timeout=5)
