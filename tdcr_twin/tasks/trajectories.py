"""Reference paths: tip positions [m] and velocities [m/s] in the base frame at times t [s].

    traj = eq15()                       # or eq17(), from_csv(path), point_to_point(...)
    traj = load("eq15")                 # a built-in path by name, or a CSV file's path
    pos, vel = traj.sample(t)           # (n, 3) each
    check_reachable(traj, statics, max_tension_n=147)   # raises UnreachablePathError
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..pcc.inverse import reach
from ..pcc.kinematics import Kinematics
from ..pcc.sampling import random_tension_sets
from ..pcc.statics import PCCStatics

__all__ = [
    "BUILT_IN",
    "Trajectory",
    "UnreachablePathError",
    "by_name",
    "load",
    "check_reachable",
    "eq15",
    "eq15_path",
    "eq17",
    "eq17_circle",
    "from_csv",
    "linsmf",
    "point_to_point",
    "random_moves",
]


def linsmf(x, a: float, b: float):
    """Linear S-shaped membership function (MATLAB's linsmf): 0 below a, 1 above b, linear between."""
    if not b > a:
        raise ValueError(f"linsmf needs a < b, got a={a}, b={b}")
    return np.clip((np.asarray(x, dtype=float) - a) / (b - a), 0.0, 1.0)


def eq15_path(t) -> np.ndarray:
    """Paper eq. 15 (Maghooli et al. 2023): t (n,) [s] -> (n, 3) tip positions [m].

    x = (0.2 + 0.025 cos 14t) sin t, y = (0.2 + 0.025 cos 14t) sin t cos t,
    z = 0.2 linsmf(sqrt(0.4^2 - x^2 - y^2), [0.25, 0.4]) + 0.2. One period is t in [0, 2 pi].
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    rad = 0.2 + 0.025 * np.cos(14.0 * t)
    x = rad * np.sin(t)
    y = rad * np.sin(t) * np.cos(t)
    z = 0.2 * linsmf(np.sqrt(0.4**2 - x**2 - y**2), 0.25, 0.4) + 0.2
    return np.stack([x, y, z], axis=1)


def eq15_velocity(t) -> np.ndarray:
    """Time derivative of eq. 15 [m/s] (linsmf is differentiated piecewise)."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    rad = 0.2 + 0.025 * np.cos(14.0 * t)
    drad = -0.35 * np.sin(14.0 * t)
    x, y = rad * np.sin(t), rad * np.sin(t) * np.cos(t)
    dx = drad * np.sin(t) + rad * np.cos(t)
    dy = drad * np.sin(2 * t) / 2 + rad * np.cos(2 * t)
    rho = np.sqrt(0.4**2 - x**2 - y**2)
    inside = (rho > 0.25) & (rho < 0.4)
    dz = np.where(inside, 0.2 / 0.15 * (-(x * dx + y * dy) / rho), 0.0)
    return np.stack([dx, dy, dz], axis=1)


def eq17_circle(t) -> np.ndarray:
    """Paper eq. 17: circle of radius 0.15 m at z = 0.48 m, x = 0.15 sin 0.1t, y = 0.15 cos 0.1t."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    return np.stack([0.15 * np.sin(0.1 * t), 0.15 * np.cos(0.1 * t), np.full_like(t, 0.48)], axis=1)


def eq17_velocity(t) -> np.ndarray:
    t = np.atleast_1d(np.asarray(t, dtype=float))
    return np.stack([0.015 * np.cos(0.1 * t), -0.015 * np.sin(0.1 * t), np.zeros_like(t)], axis=1)


@dataclass(frozen=True)
class Trajectory:
    """A reference path: ``position(t)`` and ``velocity(t)`` for t (n,) in [0, duration_s]."""

    name: str
    duration_s: float
    position: Callable[[np.ndarray], np.ndarray]
    velocity: Callable[[np.ndarray], np.ndarray]

    def sample(self, t) -> tuple[np.ndarray, np.ndarray]:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return self.position(t), self.velocity(t)


def eq15() -> Trajectory:
    """Eq. 15 over one period, 2 pi s."""
    return Trajectory("eq15", 2 * np.pi, eq15_path, eq15_velocity)


def eq17() -> Trajectory:
    """Eq. 17 over one period, 20 pi s."""
    return Trajectory("eq17", 20 * np.pi, eq17_circle, eq17_velocity)


def _interpolated(name, t_knots, p_knots) -> Trajectory:
    v_knots = np.gradient(p_knots, t_knots, axis=0)
    t0 = t_knots[0]

    def pos(t):
        tt = np.clip(np.asarray(t, dtype=float) + t0, t_knots[0], t_knots[-1])
        return np.stack([np.interp(tt, t_knots, p_knots[:, i]) for i in range(3)], axis=1)

    def vel(t):
        tt = np.clip(np.asarray(t, dtype=float) + t0, t_knots[0], t_knots[-1])
        return np.stack([np.interp(tt, t_knots, v_knots[:, i]) for i in range(3)], axis=1)

    return Trajectory(name, float(t_knots[-1] - t_knots[0]), pos, vel)


def from_csv(path: str | Path) -> Trajectory:
    """A path from a CSV of t, x, y, z ([s], [m]; a header row is optional), linearly
    interpolated, velocities from central differences; time is counted from the first row.
    Blank lines are skipped; every error names the line of the file (1-based) it is about,
    and a non-finite value (nan, inf) its column too."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"cannot read trajectory file {path}: {exc.strerror}") from exc
    rows, line_nos = [], []  # the numbers, and the line of the file each row is on
    first = True
    for k, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        cells = [c.strip() for c in line.split(",")]
        try:
            values = [float(c) for c in cells]
        except ValueError:
            if first:  # the first non-blank line may be a header row
                first = False
                continue
            raise ValueError(f"{path}:{k}: expected 4 numbers t,x,y,z, got {line!r}") from None
        if len(values) != 4:
            raise ValueError(f"{path}:{k}: expected 4 numbers t,x,y,z, got {len(values)}")
        rows.append(values)
        line_nos.append(k)
        first = False
    data = np.array(rows, dtype=float).reshape(-1, 4)
    if len(data) < 2:
        raise ValueError(f"{path}: a trajectory needs at least 2 rows, got {len(data)}")
    bad = ~np.isfinite(data)
    if bad.any():
        i, j = np.argwhere(bad)[0]  # the first bad row, then its first bad column
        raise ValueError(f"{path}:{line_nos[i]}: non-finite value {data[i, j]} in column {'txyz'[j]} "
                         "(t, x, y, z must be finite numbers)")
    step = np.diff(data[:, 0])
    if not np.all(step > 0):
        i = int(np.argmax(step <= 0)) + 1
        raise ValueError(f"{path}:{line_nos[i]}: times must increase strictly (t = {data[i, 0]:g} s after "
                         f"{data[i - 1, 0]:g} s on line {line_nos[i - 1]})")
    return _interpolated(path.stem, data[:, 0], data[:, 1:])


BUILT_IN: dict[str, Callable[[], Trajectory]] = {"eq15": eq15, "eq17": eq17}  # the paths load knows


def load(name_or_path: str | Path) -> Trajectory:
    """A built-in path by name (``BUILT_IN``: eq15, eq17) or, otherwise, the CSV file of that
    path (``from_csv``). Raises ValueError naming the built-in paths when it is neither."""
    name = str(name_or_path)
    if name in BUILT_IN:
        return BUILT_IN[name]()
    if not Path(name).is_file():
        raise ValueError(f"trajectory {name!r} is neither a built-in path ({', '.join(BUILT_IN)}) "
                         "nor an existing file (CSV of t,x,y,z)")
    return from_csv(name)


by_name = load  # the earlier name of ``load``


def point_to_point(targets_m, *, move_s: float = 3.0, dwell_s: float = 1.0, name: str = "p2p") -> Trajectory:
    """Minimum-jerk moves through ``targets_m`` (n, 3), each ``move_s`` long, with a dwell of
    ``dwell_s`` at every target. Use ``random_reachable_targets`` for random reachable ones."""
    P = np.asarray(targets_m, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) < 2 or not np.all(np.isfinite(P)):
        raise ValueError(f"targets_m must be (n >= 2, 3) finite positions, got shape {P.shape}")
    if not (move_s > 0 and dwell_s >= 0):
        raise ValueError("move_s must be > 0 and dwell_s >= 0")
    period = move_s + dwell_s

    def phase(t):
        t = np.clip(np.asarray(t, dtype=float), 0.0, (len(P) - 1) * period)
        k = np.minimum((t // period).astype(int), len(P) - 2)
        tau = np.clip((t - k * period) / move_s, 0.0, 1.0)
        return k, tau

    def pos(t):
        k, tau = phase(t)
        s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
        return P[k] + s[:, None] * (P[k + 1] - P[k])

    def vel(t):
        k, tau = phase(t)
        ds = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / move_s
        return ds[:, None] * (P[k + 1] - P[k])

    return Trajectory(name, (len(P) - 1) * period, pos, vel)


def random_reachable_targets(robot, rng: np.random.Generator, n: int, *, max_bend_rad: float = np.pi / 3):
    """``n`` tip positions the robot reaches: PCC tips of seeded tension sets (bends of each
    segment up to ``max_bend_rad``), so reachability holds by construction."""
    solver = PCCStatics(robot)
    sets = [s for s in random_tension_sets(robot, rng, 4 * n, max_bend_rad=max_bend_rad) if s.kind == "bend"][:n]
    return np.array([solver.solve(s.tensions_n).tip_m for s in sets])


def random_moves(robot, rng: np.random.Generator, n_moves: int, *, move_s: float = 1.5, dwell_s: float = 0.5,
                 max_bend_rad: float = 0.8, start_m=None, name: str = "random_moves") -> Trajectory:
    """Minimum-jerk moves between ``n_moves + 1`` seeded targets, starting at ``start_m``
    (default: the straight arm's tip): the training path of the baseline search and of the
    gain-tuning environment, neither eq. 15 nor eq. 17.

    Each target is the tip of a constant-curvature shape with both segments bent the same way
    (one bending plane, bends of up to ``max_bend_rad`` per segment), the kind of shape the
    eq. 15 path needs; 1.5 s moves of 0.1-0.3 m reach the eq. 15 tip speeds (0.2-0.35 m/s).
    """
    if not (isinstance(n_moves, int) and n_moves >= 1):
        raise ValueError(f"n_moves must be an integer >= 1, got {n_moves!r}")
    kin = Kinematics(robot)
    s = np.array([seg.length_m for seg in robot.segments])
    start = kin.tip(kin.straight_lengths_m) if start_m is None else np.asarray(start_m, dtype=float)
    if start.shape != (3,) or not np.all(np.isfinite(start)):
        raise ValueError(f"start_m must be 3 finite numbers, got {start_m!r}")
    targets = [start]
    while len(targets) < n_moves + 1:
        phi = rng.uniform(-np.pi, np.pi)
        bend = rng.uniform(0.1, max_bend_rad, robot.n_segments)
        q = np.column_stack([s, bend * np.cos(phi), bend * np.sin(phi)])
        tip = kin.tip(kin.lengths_from_config(q))
        if np.linalg.norm(tip - targets[-1]) > 0.05:  # a move worth the name
            targets.append(tip)
    return point_to_point(np.array(targets), move_s=move_s, dwell_s=dwell_s, name=name)


def with_ripple(traj: Trajectory, amplitude_m: float, rate_rad_s: float, direction, *, name: str | None = None
                ) -> Trajectory:
    """``traj`` plus a sinusoidal ripple ``amplitude_m sin(rate_rad_s t)`` along the unit vector
    ``direction``: fast reference content (eq. 15 has a 25 mm ripple at 14 rad/s) added to a
    training path without its being eq. 15. Starts at zero displacement."""
    d = np.asarray(direction, dtype=float)
    if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) == 0:
        raise ValueError(f"direction must be 3 finite numbers, not all zero, got {direction!r}")
    if not (np.isfinite(amplitude_m) and amplitude_m >= 0 and np.isfinite(rate_rad_s) and rate_rad_s >= 0):
        raise ValueError(f"amplitude and rate must be finite and >= 0, got {amplitude_m!r}, {rate_rad_s!r}")
    d = d / np.linalg.norm(d)
    a, w = float(amplitude_m), float(rate_rad_s)

    def pos(t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return traj.position(t) + a * np.sin(w * t)[:, None] * d

    def vel(t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return traj.velocity(t) + a * w * np.cos(w * t)[:, None] * d

    return Trajectory(name or f"{traj.name}+ripple", traj.duration_s, pos, vel)


class UnreachablePathError(ValueError):
    """A path leaves the workspace; ``time_s`` is the first unreachable sample."""

    def __init__(self, message: str, time_s: float):
        super().__init__(message)
        self.time_s = time_s


def check_reachable(traj: Trajectory, statics, *, max_tension_n: float, samples: int = 24, tol_m: float = 1e-3):
    """Refuse ``traj`` if any of ``samples`` evenly spaced points is out of reach with tensions
    of at most ``max_tension_n`` (PCC inverse statics, ``workspace.reach``).

    A continuation along the path: each sample's search starts from the previous sample's
    tensions and shape, and falls back to ``reach``'s other starts when that does not reach.
    Returns the tensions (samples, n_tendons) [N] that reach the samples."""
    ts = np.linspace(0.0, traj.duration_s, samples)
    length = statics.robot.total_length_m
    previous, found = None, []
    for t, p in zip(ts, traj.position(ts)):
        if np.linalg.norm(p) > length + tol_m:
            raise UnreachablePathError(
                f"path {traj.name!r} leaves the workspace at t = {t:.3f} s: {np.round(p, 4).tolist()} m is "
                f"{np.linalg.norm(p):.3f} m from the base, farther than the arm is long ({length:.3f} m)", float(t))
        out = reach(statics, p, max_tension_n=max_tension_n, tol_m=tol_m,
                    initial_tensions_n=None if previous is None else previous.tensions_n,
                    warm_start=None if previous is None else previous.statics)
        if out is None:
            raise UnreachablePathError(
                f"path {traj.name!r} leaves the workspace at t = {t:.3f} s: {np.round(p, 4).tolist()} m "
                f"is not reachable with tensions <= {max_tension_n:g} N", float(t))
        previous = out
        found.append(out.tensions_n)
    return np.array(found)
