"""Robot description of a tendon-driven continuum robot (TDCR).

A robot is a stack of segments on one elastic backbone. Each segment ends at a disk where
its own tendons terminate; spacer disks sit evenly along it (the last one is the end disk).
Every tendon runs from the fixed base disk through all disks up to the end disk of its
segment, at that segment's pitch radius and at its own angle, so the distal tendons pass
through every proximal disk. Tendons are numbered in segment order: segment 1's tendons
first (tendons 1-3 of the default arm), then segment 2's (tendons 4-6), and so on.

The description is plain data (frozen dataclasses) that validates itself on construction
and round-trips through TOML::

    robot = preset("default")
    save_toml(robot, "arm.toml")
    assert load_toml("arm.toml") == robot

Units are SI throughout; tendon angles are stored in degrees because that is how they are
drawn on a disk, and exposed in radians as ``tendon_angles_rad``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import MISSING, asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

__all__ = [
    "Backbone",
    "Disk",
    "Robot",
    "RobotDescriptionError",
    "Segment",
    "TendonLimits",
    "PRESETS",
    "from_dict",
    "load",
    "load_toml",
    "preset",
    "save_toml",
    "to_dict",
]

# Hardware limits of the ARAS rig (paper section 5.1).
LOAD_CELL_RANGE_N = 294.0  # 30 kgf load cells
TENDON_LIMIT_N = 394.0  # maximum allowable tendon tension

# Two holes closer than this on one disk are "coincident".
_MIN_HOLE_GAP_M = 1e-4


class RobotDescriptionError(ValueError):
    """A robot description is malformed; the message says what is wrong and what is allowed."""


def _positive(owner: str, name: str, value: float) -> None:
    if not value > 0 or not math.isfinite(value):
        raise RobotDescriptionError(f"{owner + '.' if owner else ''}{name} must be a positive finite number, got {value!r}")


def _non_negative(owner: str, name: str, value: float) -> None:
    if not value >= 0 or not math.isfinite(value):
        raise RobotDescriptionError(f"{owner + '.' if owner else ''}{name} must be a finite number >= 0, got {value!r}")


@dataclass(frozen=True)
class Segment:
    """One segment: its arc length, spacer disks, and the tendons that end at its last disk.

    length_m: arc length of the backbone in this segment [m].
    n_disks: disks in this segment, the end disk included; they split the segment into
        ``n_disks`` subsegments of equal length ``length_m / n_disks``.
    pitch_radius_m: distance of this segment's tendon holes from the backbone axis [m].
    tendon_angles_deg: angular position of each of its tendons on the disk, measured from
        the base frame's x axis about z [deg]. At least three.
    """

    length_m: float
    n_disks: int
    pitch_radius_m: float
    tendon_angles_deg: tuple[float, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "tendon_angles_deg", tuple(float(a) for a in self.tendon_angles_deg))
        _positive("", "length_m", self.length_m)
        if isinstance(self.n_disks, bool) or not isinstance(self.n_disks, int) or self.n_disks < 1:
            raise RobotDescriptionError(f"n_disks must be an integer >= 1, got {self.n_disks!r}")
        _positive("", "pitch_radius_m", self.pitch_radius_m)
        if len(self.tendon_angles_deg) < 3:
            raise RobotDescriptionError(
                "a segment needs at least three tendons to bend in every direction, got "
                f"{len(self.tendon_angles_deg)} (tendon_angles_deg={list(self.tendon_angles_deg)})"
            )
        for a in self.tendon_angles_deg:
            if not math.isfinite(a):
                raise RobotDescriptionError(f"tendon_angles_deg must be finite, got {a!r}")
        holes = self.pitch_radius_m * np.stack(
            [np.cos(self.tendon_angles_rad), np.sin(self.tendon_angles_rad)], axis=1
        )
        for i in range(len(holes)):
            for j in range(i + 1, len(holes)):
                gap = float(np.linalg.norm(holes[i] - holes[j]))
                if gap < _MIN_HOLE_GAP_M:
                    raise RobotDescriptionError(
                        f"tendon holes at {self.tendon_angles_deg[i]} deg and "
                        f"{self.tendon_angles_deg[j]} deg coincide (gap {gap * 1e3:.3g} mm); "
                        f"holes on a disk must be at least {_MIN_HOLE_GAP_M * 1e3:g} mm apart"
                    )

    @property
    def n_tendons(self) -> int:
        return len(self.tendon_angles_deg)

    @property
    def tendon_angles_rad(self) -> np.ndarray:
        return np.deg2rad(np.asarray(self.tendon_angles_deg, dtype=float))

    @property
    def subsegment_length_m(self) -> float:
        return self.length_m / self.n_disks


@dataclass(frozen=True)
class Backbone:
    """The elastic backbone: a solid rod (inner_radius_m = 0) or a tube.

    youngs_modulus_pa [Pa], poisson_ratio [-], outer_radius_m and inner_radius_m [m],
    linear_mass_kg_m: mass per unit length [kg/m].
    """

    youngs_modulus_pa: float
    poisson_ratio: float
    outer_radius_m: float
    linear_mass_kg_m: float
    inner_radius_m: float = 0.0

    def __post_init__(self) -> None:
        _positive("backbone", "youngs_modulus_pa", self.youngs_modulus_pa)
        if not (-1.0 < self.poisson_ratio < 0.5):
            raise RobotDescriptionError(
                f"backbone.poisson_ratio must lie in (-1, 0.5), got {self.poisson_ratio!r}"
            )
        _positive("backbone", "outer_radius_m", self.outer_radius_m)
        _non_negative("backbone", "inner_radius_m", self.inner_radius_m)
        if self.inner_radius_m >= self.outer_radius_m:
            raise RobotDescriptionError(
                f"backbone.inner_radius_m ({self.inner_radius_m}) must be smaller than "
                f"outer_radius_m ({self.outer_radius_m}); use 0 for a solid rod"
            )
        _non_negative("backbone", "linear_mass_kg_m", self.linear_mass_kg_m)

    @property
    def second_moment_m4(self) -> float:
        """Area moment of inertia I = pi (r_o^4 - r_i^4) / 4 [m^4]."""
        return math.pi * (self.outer_radius_m**4 - self.inner_radius_m**4) / 4.0

    @property
    def bending_stiffness_nm2(self) -> float:
        """E I [N m^2]."""
        return self.youngs_modulus_pa * self.second_moment_m4

    @property
    def shear_modulus_pa(self) -> float:
        """G = E / (2 (1 + nu)) [Pa]."""
        return self.youngs_modulus_pa / (2.0 * (1.0 + self.poisson_ratio))

    @property
    def torsional_stiffness_nm2(self) -> float:
        """G J with the polar moment J = 2 I [N m^2]."""
        return self.shear_modulus_pa * 2.0 * self.second_moment_m4


@dataclass(frozen=True)
class Disk:
    """A spacer disk: mass_kg [kg], radius_m [m], thickness_m [m]. All disks are alike."""

    mass_kg: float
    radius_m: float
    thickness_m: float

    def __post_init__(self) -> None:
        _non_negative("disk", "mass_kg", self.mass_kg)
        _positive("disk", "radius_m", self.radius_m)
        _positive("disk", "thickness_m", self.thickness_m)


@dataclass(frozen=True)
class TendonLimits:
    """Tension limits [N]: the configured working limit and the two hardware limits."""

    working_limit_n: float
    load_cell_range_n: float = LOAD_CELL_RANGE_N
    tendon_limit_n: float = TENDON_LIMIT_N

    def __post_init__(self) -> None:
        _positive("tendons", "working_limit_n", self.working_limit_n)
        _positive("tendons", "load_cell_range_n", self.load_cell_range_n)
        _positive("tendons", "tendon_limit_n", self.tendon_limit_n)
        hardware = min(self.load_cell_range_n, self.tendon_limit_n)
        if self.working_limit_n > hardware:
            raise RobotDescriptionError(
                f"tendons.working_limit_n ({self.working_limit_n} N) is above the hardware limit: "
                f"it must be at most min(load_cell_range_n={self.load_cell_range_n} N, "
                f"tendon_limit_n={self.tendon_limit_n} N) = {hardware} N"
            )


@dataclass(frozen=True)
class Robot:
    """A complete TDCR: segments from base to tip, backbone, disks, limits and gravity.

    gravity_m_s2: gravity vector in the base frame [m/s^2]; (0, 0, -9.81) is an upright arm.

    Holes of one segment's tendons must not coincide. A distal tendon may run through the
    same hole of a proximal disk as a proximal tendon (the rao2021 benchmark does: both
    segments have tendons at 90, -30 and 210 deg); the models treat the two as independent
    strings in one guide hole.
    """

    name: str
    segments: tuple[Segment, ...]
    backbone: Backbone
    disk: Disk
    tendons: TendonLimits
    gravity_m_s2: tuple[float, float, float] = (0.0, 0.0, -9.81)
    notes: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "segments", tuple(self.segments))
        g = tuple(float(x) for x in self.gravity_m_s2)
        if len(g) != 3 or not all(math.isfinite(x) for x in g):
            raise RobotDescriptionError(f"gravity_m_s2 must be three finite numbers, got {self.gravity_m_s2!r}")
        object.__setattr__(self, "gravity_m_s2", g)
        if not self.segments:
            raise RobotDescriptionError("a robot needs at least one segment, got none")
        for k, seg in enumerate(self.segments, start=1):
            if seg.pitch_radius_m <= self.backbone.outer_radius_m:
                raise RobotDescriptionError(
                    f"segment {k}: pitch_radius_m ({seg.pitch_radius_m}) must be larger than the "
                    f"backbone outer_radius_m ({self.backbone.outer_radius_m})"
                )
            if seg.pitch_radius_m >= self.disk.radius_m:
                raise RobotDescriptionError(
                    f"segment {k}: pitch_radius_m ({seg.pitch_radius_m}) must be smaller than "
                    f"disk.radius_m ({self.disk.radius_m}) so the holes lie on the disk"
                )
            if self.disk.thickness_m >= seg.subsegment_length_m * (1.0 - 1e-9):
                raise RobotDescriptionError(
                    f"segment {k}: disks are {seg.subsegment_length_m * 1e3:.3g} mm apart but "
                    f"disk.thickness_m ({self.disk.thickness_m}) is not smaller than that; it must be "
                    "smaller than length_m / n_disks"
                )

    # --- derived quantities -------------------------------------------------------------
    @property
    def n_segments(self) -> int:
        return len(self.segments)

    @property
    def n_tendons(self) -> int:
        return sum(s.n_tendons for s in self.segments)

    @property
    def n_disks(self) -> int:
        """Disks above the base, over all segments."""
        return sum(s.n_disks for s in self.segments)

    @property
    def total_length_m(self) -> float:
        return sum(s.length_m for s in self.segments)

    @property
    def tendon_segment(self) -> np.ndarray:
        """(n_tendons,) int: index of the segment at whose end disk each tendon terminates."""
        return np.repeat(np.arange(self.n_segments), [s.n_tendons for s in self.segments])

    @property
    def tendon_angles_rad(self) -> np.ndarray:
        """(n_tendons,) angular position of each tendon's holes [rad]."""
        return np.concatenate([s.tendon_angles_rad for s in self.segments])

    @property
    def tendon_radii_m(self) -> np.ndarray:
        """(n_tendons,) pitch radius of each tendon's holes [m]."""
        return np.concatenate([np.full(s.n_tendons, s.pitch_radius_m) for s in self.segments])

    @property
    def tendon_holes_m(self) -> np.ndarray:
        """(n_tendons, 3) hole position of each tendon in its disk's frame [m]."""
        a, r = self.tendon_angles_rad, self.tendon_radii_m
        return np.stack([r * np.cos(a), r * np.sin(a), np.zeros_like(a)], axis=1)

    @property
    def tendon_end_disk(self) -> np.ndarray:
        """(n_tendons,) int: number (1-based, base disk = 0) of the disk where each tendon ends."""
        ends = np.cumsum([s.n_disks for s in self.segments])
        return ends[self.tendon_segment]

    @property
    def subsegment_lengths_m(self) -> np.ndarray:
        """(n_disks,) length of each subsegment, base to tip [m]."""
        return np.concatenate([np.full(s.n_disks, s.subsegment_length_m) for s in self.segments])

    @property
    def disk_segment(self) -> np.ndarray:
        """(n_disks,) int: segment index of each disk above the base."""
        return np.repeat(np.arange(self.n_segments), [s.n_disks for s in self.segments])

    def with_gravity(self, gravity_m_s2) -> "Robot":
        """A copy of this robot with another gravity vector."""
        return from_dict({**to_dict(self), "gravity_m_s2": [float(x) for x in gravity_m_s2]})


# --- dict and TOML --------------------------------------------------------------------------
_TOP_KEYS = {"name": str, "notes": str, "gravity_m_s2": list, "backbone": dict, "disk": dict,
             "tendons": dict, "segments": list}
_REQUIRED_TOP = ("name", "backbone", "disk", "tendons", "segments")


def _type_name(t) -> str:
    return {float: "a number", int: "an integer", str: "a string", list: "an array", dict: "a table"}.get(t, t.__name__)


def _check_value(where: str, value: Any, expected) -> Any:
    """Return ``value`` converted to ``expected`` or raise with the field and types named."""
    if expected is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise RobotDescriptionError(f"{where} must be a number, got {type(value).__name__} {value!r}")
        return float(value)
    if expected is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise RobotDescriptionError(f"{where} must be an integer, got {type(value).__name__} {value!r}")
        return value
    if not isinstance(value, expected):
        raise RobotDescriptionError(
            f"{where} must be {_type_name(expected)}, got {type(value).__name__} {value!r}"
        )
    return value


def _build(cls, where: str, label: str, table: Any):
    """Construct dataclass ``cls`` from a TOML table, rejecting unknown keys and wrong types.

    ``where`` names the table in messages ("[backbone]", "segment 2"), ``label`` prefixes
    its field names ("backbone.", "segment 2: ").
    """
    _check_value(where.strip("[]"), table, dict)
    hints = {f.name: f for f in fields(cls)}
    unknown = sorted(set(table) - set(hints))
    if unknown:
        raise RobotDescriptionError(f"unknown key(s) {unknown} in {where}; allowed keys: {sorted(hints)}")
    kwargs = {}
    for name, f in hints.items():
        if name not in table:
            if f.default is not MISSING:
                continue
            raise RobotDescriptionError(f"{where} is missing the required key '{name}'")
        value = table[name]
        if f.type in ("float", float):
            kwargs[name] = _check_value(f"{label}{name}", value, float)
        elif f.type in ("int", int):
            kwargs[name] = _check_value(f"{label}{name}", value, int)
        elif name == "tendon_angles_deg":
            _check_value(f"{label}{name}", value, list)
            kwargs[name] = tuple(_check_value(f"{label}{name}[{i}]", v, float) for i, v in enumerate(value))
        else:
            kwargs[name] = value
    return cls(**kwargs)


def _build_segment(k: int, table: Any) -> Segment:
    """Segment k (1-based) of a description; every message says which segment."""
    if not isinstance(table, dict):
        raise RobotDescriptionError(f"segment {k} must be a table, got {type(table).__name__} {table!r}")
    try:
        return _build(Segment, "the segment", "", table)
    except RobotDescriptionError as exc:
        raise RobotDescriptionError(f"segment {k}: {exc}") from None


def from_dict(data: dict) -> Robot:
    """Build and validate a Robot from a plain dict (the parsed TOML document)."""
    _check_value("robot description", data, dict)
    unknown = sorted(set(data) - set(_TOP_KEYS))
    if unknown:
        raise RobotDescriptionError(f"unknown top-level key(s) {unknown}; allowed keys: {sorted(_TOP_KEYS)}")
    for key in _REQUIRED_TOP:
        if key not in data:
            raise RobotDescriptionError(f"the robot description is missing the required key '{key}'")
    for key, t in _TOP_KEYS.items():
        if key in data:
            _check_value(key, data[key], t)
    gravity = data.get("gravity_m_s2", [0.0, 0.0, -9.81])
    if len(gravity) != 3:
        raise RobotDescriptionError(f"gravity_m_s2 must have 3 components, got {len(gravity)}")
    gravity = tuple(_check_value(f"gravity_m_s2[{i}]", g, float) for i, g in enumerate(gravity))
    if not data["segments"]:
        raise RobotDescriptionError("a robot needs at least one [[segments]] table, got none")
    segments = tuple(_build_segment(k, s) for k, s in enumerate(data["segments"], start=1))
    return Robot(
        name=data["name"],
        notes=data.get("notes", ""),
        gravity_m_s2=gravity,
        segments=segments,
        backbone=_build(Backbone, "[backbone]", "backbone.", data["backbone"]),
        disk=_build(Disk, "[disk]", "disk.", data["disk"]),
        tendons=_build(TendonLimits, "[tendons]", "tendons.", data["tendons"]),
    )


def to_dict(robot: Robot) -> dict:
    """Plain-dict form of a Robot, as written to TOML."""
    d = asdict(robot)
    d["gravity_m_s2"] = list(robot.gravity_m_s2)
    d["segments"] = [{**s, "tendon_angles_deg": list(s["tendon_angles_deg"])} for s in d["segments"]]
    return d


def loads_toml(text: str) -> Robot:
    """Parse a robot description from TOML text."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise RobotDescriptionError(f"not valid TOML: {exc}") from exc
    return from_dict(data)


def load_toml(path: str | Path) -> Robot:
    """Load a robot description from a TOML file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise RobotDescriptionError(f"cannot read robot file {path}: {exc.strerror}") from exc
    try:
        return loads_toml(text)
    except RobotDescriptionError as exc:
        raise RobotDescriptionError(f"{path}: {exc}") from exc


def dumps_toml(robot: Robot) -> str:
    return tomli_w.dumps(to_dict(robot))


def save_toml(robot: Robot, path: str | Path) -> None:
    """Write a robot description as TOML; ``load_toml`` reads it back equal."""
    Path(path).write_text(dumps_toml(robot), encoding="utf-8")


# --- presets --------------------------------------------------------------------------------
def _arm(name: str, segment_length_m: float, notes: str) -> Robot:
    """The seed-like two-segment arm of ``_default`` with segments of ``segment_length_m``."""
    return Robot(
        name=name,
        notes=notes,
        segments=(
            Segment(length_m=segment_length_m, n_disks=10, pitch_radius_m=0.025,
                    tendon_angles_deg=(90.0, 210.0, 330.0)),
            Segment(length_m=segment_length_m, n_disks=10, pitch_radius_m=0.025,
                    tendon_angles_deg=(30.0, 150.0, 270.0)),
        ),
        backbone=Backbone(youngs_modulus_pa=54e9, poisson_ratio=0.3, outer_radius_m=1.5e-3,
                          linear_mass_kg_m=0.0456),
        disk=Disk(mass_kg=0.010, radius_m=0.030, thickness_m=0.003),
        tendons=TendonLimits(working_limit_n=147.0),
        gravity_m_s2=(0.0, 0.0, -9.81),
    )


def _default() -> Robot:
    """Our seed-like arm: two 0.20 m segments, ten PMMA disks each, a 3 mm Nitinol rod.

    Where each number comes from (docs/default_robot.md has the derivation):
    - length 2 x 0.20 m: the eq. 15 path (the paper's simulation path) starts at (0, 0, 0.40),
      the tip of this arm when straight, and stays about 0.38-0.40 m from the base, so the
      whole path is gentle bends of both segments the same way (as Rao et al.'s 2 x 0.2 m
      benchmark, whose model the paper's simulation used). The eq. 17 circle (the paper's
      hardware path) lies 0.503 m from the base: the ``long`` preset reaches it.
    - backbone: superelastic Nitinol rod, E = 54 GPa and nu = 0.3 as in Rao et al. 2021,
      3 mm diameter; density 6450 kg/m^3 gives 0.0456 kg/m.
    - disks: PMMA (1180 kg/m^3), 60 mm diameter, 3 mm thick: 10.0 g each (holes neglected).
    - tendons on a 25 mm pitch radius; proximal at 90/210/330 deg, distal rotated by 60 deg
      so that no two holes of a disk coincide.
    - working limit 147 N: half of the 294 N load-cell range.
    """
    return _arm("default", 0.20, "Seed-like two-segment, six-tendon arm, upright under gravity; "
                "reaches the eq. 15 path.")


def _long() -> Robot:
    """The default arm with 0.254 m segments, for the eq. 17 circle (r = 0.15 m at z = 0.48 m,
    0.503 m from the base): there the arm is bent about 0.6 rad, both segments nearly alike,
    the shape transpose-Jacobian control settles into. On longer arms the circle needs the
    distal segment bent more than the proximal one, a mode the tip height hardly responds to:
    at 0.26 m the tip stalled 12.6 mm above the circle (docs/default_robot.md). The eq. 15
    path needs an S-curl of this arm, which that control does not reach from straight."""
    return _arm("long", 0.254, "The default arm with 0.254 m segments; reaches the eq. 17 circle.")


def _rao2021() -> Robot:
    """Benchmark robot of Rao et al. 2021 (Frontiers in Robotics and AI 7:630245)."""
    return Robot(
        name="rao2021",
        notes="Benchmark TDCR of Rao et al. 2021: 2 x 200 mm, 10 disks per segment, gravity off.",
        segments=(
            Segment(length_m=0.2, n_disks=10, pitch_radius_m=0.010, tendon_angles_deg=(90.0, -30.0, 210.0)),
            Segment(length_m=0.2, n_disks=10, pitch_radius_m=0.010, tendon_angles_deg=(90.0, -30.0, 210.0)),
        ),
        backbone=Backbone(youngs_modulus_pa=54e9, poisson_ratio=0.3, outer_radius_m=0.7e-3,
                          linear_mass_kg_m=0.0115),
        # Disk mass 0.2 g as in the benchmark; radius and thickness are not used by its
        # model: 12 mm and 1.5 mm are typical of its printed disks.
        disk=Disk(mass_kg=0.2e-3, radius_m=0.012, thickness_m=0.0015),
        # Not part of the benchmark: 20 N is about 2.5 times the tension that bends one
        # segment by 90 deg alone (theta E I / (r L) = 8 N).
        tendons=TendonLimits(working_limit_n=20.0),
        gravity_m_s2=(0.0, 0.0, 0.0),
    )


PRESETS = {"default": _default, "long": _long, "rao2021": _rao2021}


def preset(name: str) -> Robot:
    """A built-in robot by name: 'default', 'long' or 'rao2021'."""
    try:
        return PRESETS[name]()
    except KeyError:
        raise RobotDescriptionError(f"unknown preset {name!r}; available: {sorted(PRESETS)}") from None


def load(name_or_path: str | Path) -> Robot:
    """A preset by name, or a robot from a TOML file path."""
    if str(name_or_path) in PRESETS:
        return preset(str(name_or_path))
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        return load_toml(path)
    raise RobotDescriptionError(
        f"{name_or_path!r} is neither a preset ({sorted(PRESETS)}) nor an existing .toml file"
    )
