"""The rig's description: which robot, how its servos, load cells and cameras are wired, the
inner loop and the safety limits. One TOML file (``configs/rig.toml``) serves the real robot
and the emulator, so both run the same numbers.

    cfg = RigConfig.load("configs/rig.toml")

Every field is checked on load; an unknown key or a wrong type names the key and the file.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from .ax12a import TICKS_MAX, TICKS_PER_RAD

__all__ = ["CameraSetup", "InnerLoop", "RigConfig", "SafetyLimits", "ServoSetup", "DEFAULT_RIG"]

DEFAULT_RIG = Path(__file__).resolve().parents[2] / "configs" / "rig.toml"


def read_toml(path: str | Path, what: str, error=ValueError) -> dict:
    """A TOML file as a dict; ``error`` (a ValueError) naming the file when it is missing or
    not TOML."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise error(f"{what} {path} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML: {exc}") from None


class RigConfigError(ValueError):
    """A rig file that cannot describe a rig (the message names the file and the key)."""


def winding_rad(ticks, zero_ticks, direction: int) -> np.ndarray:
    """Winding angle [rad] of servo positions [ticks]: 0 at ``zero_ticks`` (the taut-straight
    position), positive in the winding ``direction`` (+1: increasing ticks wind)."""
    return direction * (np.asarray(ticks, float) - np.asarray(zero_ticks, float)) / TICKS_PER_RAD


@dataclass(frozen=True)
class ServoSetup:
    """The six AX-12A servos that wind the tendons (IDs in tendon order 1..6).

    pulley_radius_m: radius the tendon winds on [m].
    zero_ticks: per servo, the position [ticks] at which its tendon is just taut on the
        straight arm (found at set-up: the first run's pretension phase logs it).
    direction: +1 if increasing ticks winds the tendon (shortens it), -1 otherwise.
    min_ticks, max_ticks: the angle limits written to the servos; they bound the tendon
        travel (max - zero ticks of winding is the most tendon a servo can take in).
    compliance_margin, compliance_slope, torque_limit, moving_speed: written at set-up
        (AX-12A units: ticks, slope code, 0.1 %, 0.111 rpm with 0 = no speed control).
    """

    ids: tuple[int, ...] = (1, 2, 3, 4, 5, 6)
    pulley_radius_m: float = 0.015
    zero_ticks: tuple[int, ...] = (500, 500, 500, 500, 500, 500)
    direction: int = 1
    min_ticks: int = 50
    max_ticks: int = 1000
    compliance_margin: int = 1
    compliance_slope: int = 32
    torque_limit: int = 1023
    moving_speed: int = 0

    def winding_rad(self, ticks) -> np.ndarray:
        """Winding angle [rad] from servo positions [ticks] (0 at the taut-straight position)."""
        return winding_rad(ticks, self.zero_ticks, self.direction)

    def ticks(self, winding_rad) -> np.ndarray:
        """Servo goal positions [ticks] (integers, within the angle limits) for winding angles."""
        t = np.asarray(self.zero_ticks, float) + self.direction * np.asarray(winding_rad, float) * TICKS_PER_RAD
        return np.clip(np.round(t), self.min_ticks, self.max_ticks).astype(int)

    def winding_range_rad(self) -> tuple[float, float]:
        """The winding angles the angle limits allow on every servo [rad]."""
        lo = self.winding_rad(np.full(len(self.ids), self.min_ticks if self.direction > 0 else self.max_ticks))
        hi = self.winding_rad(np.full(len(self.ids), self.max_ticks if self.direction > 0 else self.min_ticks))
        return float(lo.max()), float(hi.min())


@dataclass(frozen=True)
class InnerLoop:
    """The per-tendon tension PI (``tdcr_twin.control.inner``) and the bus cycle.

    period_s: inner period (load-cell rate) [s]; the MTJ runs every whole number of these, its
    controller's period (``MTJParams.dt_s``; ``cascade.outer_every``); bandwidth_hz and rate_limit_rad_s: see
    ``TensionPIParams.from_stiffness``; series_stiffness_n_m: stiffness of tendon, spring
    and load cell in series [N/m] (measure it: tension against winding angle).
    """

    period_s: float = 0.01
    bandwidth_hz: float = 3.0
    rate_limit_rad_s: float = 6.0
    series_stiffness_n_m: float = 3000.0


@dataclass(frozen=True)
class SafetyLimits:
    """min_pretension_n: desired tensions never go below it (a slack tendon jumps off its
    pulley) [N]; soft_limit_n: desired tensions are clamped to it [N]; trip_limit_n: a
    measured tension above it trips (torque off) [N]; pretension_timeout_s: the taut-up
    phase must finish within it; loadcell_stall_cycles: inner cycles without a new
    load-cell sample before a trip; tip_lost_s: how long the camera tip may be invalid
    before a trip [s]; serial_error_threshold: consecutive bus failures before a trip;
    negative_tension_n: a reading below minus this trips [N]; stuck_s: how long a tension
    loop may sit at its angle limit more than 1 N from its target [s]."""

    min_pretension_n: float = 1.0
    soft_limit_n: float = 40.0
    trip_limit_n: float = 60.0
    pretension_timeout_s: float = 10.0
    loadcell_stall_cycles: int = 5
    tip_lost_s: float = 0.5
    serial_error_threshold: int = 3
    negative_tension_n: float = 2.0
    stuck_s: float = 0.5


@dataclass(frozen=True)
class CameraSetup:
    """Camera resolution and the tip marker's HSV thresholds (OpenCV: H 0-179)."""

    width: int = 640
    height: int = 480
    fps: float = 30.0
    hsv_low: tuple[int, int, int] = (20, 120, 120)
    hsv_high: tuple[int, int, int] = (35, 255, 255)
    max_reprojection_px: float = 3.0


@dataclass(frozen=True)
class RigConfig:
    robot: str = "long"
    baud: int = 1_000_000
    board_id: int = 100
    servos: ServoSetup = field(default_factory=ServoSetup)
    inner: InnerLoop = field(default_factory=InnerLoop)
    safety: SafetyLimits = field(default_factory=SafetyLimits)
    cameras: CameraSetup = field(default_factory=CameraSetup)
    source: str = "built-in defaults"

    def __post_init__(self):
        s, i, f = self.servos, self.inner, self.safety
        checks = [
            (len(s.ids) == len(s.zero_ticks) == 6, "servos.ids and servos.zero_ticks need 6 entries"),
            (len(set(s.ids)) == 6 and all(1 <= x <= 252 for x in s.ids), "servos.ids must be 6 distinct IDs 1-252"),
            (self.board_id not in s.ids and 1 <= self.board_id <= 252, "board_id must be 1-252 and not a servo ID"),
            (s.pulley_radius_m > 0, "servos.pulley_radius_m must be > 0"),
            (s.direction in (1, -1), "servos.direction must be 1 or -1"),
            (0 <= s.min_ticks < s.max_ticks <= TICKS_MAX, "servos.min_ticks < max_ticks within 0-1023"),
            (all(s.min_ticks <= z <= s.max_ticks for z in s.zero_ticks), "servos.zero_ticks within the angle limits"),
            (i.period_s > 0, "inner.period_s > 0"),
            (i.bandwidth_hz > 0 and i.rate_limit_rad_s > 0 and i.series_stiffness_n_m > 0,
             "inner.bandwidth_hz, rate_limit_rad_s, series_stiffness_n_m must be > 0"),
            (0 <= f.min_pretension_n < f.soft_limit_n < f.trip_limit_n,
             "safety: 0 <= min_pretension_n < soft_limit_n < trip_limit_n"),
            (f.pretension_timeout_s > 0 and f.tip_lost_s > 0 and f.loadcell_stall_cycles >= 1
             and f.serial_error_threshold >= 1 and f.negative_tension_n > 0 and f.stuck_s > 0,
             "safety timeouts and thresholds must be > 0"),
            (self.baud > 0, "baud must be > 0"),
        ]
        for ok, message in checks:
            if not ok:
                raise RigConfigError(f"{self.source}: {message}")

    @classmethod
    def load(cls, path: str | Path = DEFAULT_RIG) -> "RigConfig":
        return cls.from_dict(read_toml(path, "rig file", RigConfigError), source=str(path))

    @classmethod
    def from_dict(cls, data: dict, source: str = "<dict>") -> "RigConfig":
        sections = {"servos": ServoSetup, "inner": InnerLoop, "safety": SafetyLimits, "cameras": CameraSetup}
        kw = {}
        for key, value in data.items():
            if key in sections:
                if not isinstance(value, dict):
                    raise RigConfigError(f"{source}: [{key}] must be a table")
                kw[key] = _build(sections[key], value, f"{source} [{key}]")
            elif key in ("robot", "baud", "board_id"):
                kw[key] = _typed(key, value, {"robot": str, "baud": int, "board_id": int}[key], source)
            else:
                raise RigConfigError(f"{source}: unknown key {key!r} (allowed: robot, baud, board_id, "
                                     f"{', '.join(f'[{s}]' for s in sections)})")
        return cls(**kw, source=source)


def _typed(key, value, typ, where):
    if typ is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if typ is tuple:
        if not isinstance(value, list):
            raise RigConfigError(f"{where}: {key} must be a list, got {value!r}")
        return tuple(value)
    if not isinstance(value, typ) or isinstance(value, bool):
        raise RigConfigError(f"{where}: {key} must be {typ.__name__}, got {value!r}")
    return value


def _build(cls, table: dict, where: str):
    types = {f.name: f.type for f in fields(cls)}
    kw = {}
    for key, value in table.items():
        if key not in types:
            raise RigConfigError(f"{where}: unknown key {key!r} (allowed: {', '.join(types)})")
        t = types[key]
        typ = tuple if str(t).startswith("tuple") else {"float": float, "int": int, "str": str}.get(str(t), object)
        kw[key] = _typed(key, value, typ, where)
    return cls(**kw)
