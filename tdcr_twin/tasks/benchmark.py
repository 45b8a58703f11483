"""Workspace benchmark of the MTJ controller family: seeded reachable targets and tracking
paths over the whole workspace of an arm, hold and path runs, and the workspace picture.

    robot = preset("long")
    targets = benchmark_targets(robot, np.random.default_rng(0), 24)
    r = hold_run(robot, CONTROLLER_SPECS["fixed-compliance"], "pcc", None, targets[0].tip_m)
    r["final_error_m"], r["settling_s"], r["held"]
    paths = benchmark_paths(robot, np.random.default_rng(0))
    plot_workspace(results, "workspace.png")
    train = training_paths(robot, np.random.default_rng(0), 8)   # its own stream: not these paths

``bench/studies/workspace_control.py`` runs it for every arm, plant and controller. ``training_paths``
is the reference source of the gain searches and of the gain-tuning environment: it shares the
target recipe but never the benchmark's draws (see its docstring).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..control.baselines import baseline_params, make_controller, make_tuner
from ..control import build_controller
from ..pcc.inverse import tensions_for_bending
from ..pcc.statics import PCCStatics, StaticsConvergenceError
from ..robot import Robot
from .evaluation import TrackingResult, track
from .plants import PCCPlant, PlantVariant, TwinPlant
from .trajectories import Trajectory, UnreachablePathError, check_reachable, point_to_point, with_ripple

__all__ = ["BenchmarkTarget", "CONTROLLER_SPECS", "ControllerSpec", "HELD_TOL_M", "TARGET_KINDS",
           "TRAINING_SEED_OFFSET", "benchmark_paths", "benchmark_targets", "hold_run", "path_run",
           "plot_workspace", "training_paths"]

TARGET_KINDS = ("single", "s_shape", "same_way", "distal", "general")
MAX_TARGET_TENSION_N = 60.0  # the largest tension of a target's tension set [N]
MIN_TIP_HEIGHT_FRACTION = 0.15  # a target's tip at least this fraction of the arm's length above the base
HELD_TOL_M = 2e-3  # a target is held when the final error is at most this [m]


@dataclass(frozen=True)
class BenchmarkTarget:
    """A workspace target: the PCC equilibrium tip (3,) [m] under ``tensions_n`` (n_tendons,) [N]."""

    kind: str
    tensions_n: np.ndarray
    tip_m: np.ndarray

    def as_dict(self) -> dict:
        return {"kind": self.kind, "tensions_n": self.tensions_n.tolist(), "tip_m": self.tip_m.tolist()}


def _draw_tensions(robot: Robot, rng: np.random.Generator, kind: str, max_bend_rad: float) -> np.ndarray:
    """One tension set of ``kind`` (recipe: ``benchmark_targets``)."""
    K, seg = robot.n_segments, robot.tendon_segment
    ei = robot.backbone.bending_stiffness_nm2

    def bends(theta, phi):
        return np.column_stack([theta * np.cos(phi), theta * np.sin(phi)])

    phi0 = rng.uniform(-np.pi, np.pi)
    if kind == "single":
        i = int(rng.integers(robot.n_tendons))
        s = robot.segments[seg[i]]
        T = np.zeros(robot.n_tendons)
        # a deep bend: 40-100 % of the tension that bends the tendon's segment by max_bend_rad
        T[i] = rng.uniform(0.4, 1.0) * max_bend_rad * ei / (s.pitch_radius_m * s.length_m)
        return T
    if kind == "s_shape":
        theta = np.concatenate([rng.uniform(0.2, 0.6 * max_bend_rad, K - 1), [rng.uniform(0.4, max_bend_rad)]])
        phi = np.where(np.arange(K) % 2 == K % 2, phi0 + np.pi, phi0)  # neighbours bent opposite ways
        T = tensions_for_bending(robot, bends(theta, phi))
    elif kind == "same_way":
        T = tensions_for_bending(robot, bends(rng.uniform(0.15, 0.8 * max_bend_rad, K), np.full(K, phi0)))
    elif kind == "distal":
        theta = np.zeros(K)
        theta[-1] = rng.uniform(0.2, max_bend_rad)
        T = tensions_for_bending(robot, bends(theta, np.full(K, phi0)))
        T[seg != K - 1] = 0.0  # the distal tendons alone (they bend the proximal segments too)
        return T
    else:  # "general": every segment its own bend and azimuth
        T = tensions_for_bending(robot, bends(rng.uniform(0.0, 0.8 * max_bend_rad, K), rng.uniform(-np.pi, np.pi, K)))
    return T + rng.uniform(0.0, 3.0, K)[seg]  # a common-mode pretension per segment


def _equilibrium_targets(robot: Robot, rng: np.random.Generator, n: int, *, kinds=TARGET_KINDS,
                         max_bend_rad: float = 1.4, max_tension_n: float = MAX_TARGET_TENSION_N,
                         min_height_fraction: float = MIN_TIP_HEIGHT_FRACTION) -> list[BenchmarkTarget]:
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    if not 0 < max_tension_n <= robot.tendons.working_limit_n:
        raise ValueError(f"max_tension_n must be in (0, {robot.tendons.working_limit_n}] N, got {max_tension_n!r}")
    solver = PCCStatics(robot)
    out: list[BenchmarkTarget] = []
    attempts = 0
    while len(out) < n:
        kind = kinds[len(out) % len(kinds)]
        attempts += 1
        if attempts > 50 * n:
            raise RuntimeError(f"could not draw {n} targets for robot {robot.name!r} within {max_tension_n} N "
                               f"and above {min_height_fraction} x its length (got {len(out)})")
        T = _draw_tensions(robot, rng, kind, max_bend_rad)
        if T.max() > max_tension_n or T.min() < 0:
            continue
        try:
            res = solver.solve(T)
        except StaticsConvergenceError:
            continue
        if res.tip_m[2] < min_height_fraction * robot.total_length_m or res.disk_positions_m[1:, 2].min() <= 0:
            continue
        out.append(BenchmarkTarget(kind, T.copy(), res.tip_m.copy()))
    return out


def benchmark_targets(robot: Robot, rng: np.random.Generator, n: int, *, max_tension_n: float = MAX_TARGET_TENSION_N,
                      kinds=TARGET_KINDS) -> list[BenchmarkTarget]:
    """``n`` seeded reachable targets over the whole workspace of ``robot``.

    Each target is the tip of a PCC equilibrium (``PCCStatics(robot).solve(T).tip_m``, the
    robot's gravity) under a tension set T of one of five kinds, taken in turn:

    - ``single``: one random tendon alone at 40-100 % of the tension that bends its segment by
      1.4 rad (deep single bends; a distal tendon bends both segments);
    - ``s_shape``: the distal segment bent 0.4-1.4 rad, the proximal one 0.2-0.84 rad the
      opposite way (``workspace.tensions_for_bending``, pure-moment tensions);
    - ``same_way``: both segments bent 0.15-1.12 rad in one azimuth;
    - ``distal``: the distal tendons alone, for a distal bend of 0.2-1.4 rad;
    - ``general``: each segment 0-1.12 rad in its own azimuth;

    azimuths uniform in [-pi, pi); the three bending kinds add a common-mode pretension of
    0-3 N per segment. A draw is rejected and redrawn when its largest tension exceeds
    ``max_tension_n`` (60 N, well inside the working limit), when the statics do not converge,
    when the tip is lower than 0.15 x the arm's length, or when a disk is at or below the base
    plane; so the targets span all azimuths and heights from near the straight arm down to
    deep curls. Returns a list of ``BenchmarkTarget`` (kind, tensions, tip).
    """
    return _equilibrium_targets(robot, rng, n, kinds=kinds, max_tension_n=max_tension_n)


# --- tracking paths -----------------------------------------------------------------------
MAX_PATH_TENSION_N = 60.0  # every benchmark and training path is reachable within this [N]
PATH_CHECK_SAMPLES = 24
MAX_SLOW_PATH_S = 30.0  # a slow path stops after this [s], before its turn is complete if need be


def _shell(L: float, theta, phi, depth: float):
    """Tip of a constant-curvature arm of length ``L`` bent by ``theta`` [rad] in azimuth
    ``phi``, scaled by (1 - depth) towards the base, and its derivatives by theta and phi.
    theta, phi (n,) -> three (n, 3) arrays [m, m/rad, m/rad]."""
    th = np.asarray(theta, dtype=float)[:, None]
    ph = np.asarray(phi, dtype=float)[:, None]
    k = (1.0 - depth) * L
    a, b = np.sin(th) / th, (1.0 - np.cos(th)) / th  # z / L and r / L of the bent arm
    da, db = (th * np.cos(th) - np.sin(th)) / th**2, (th * np.sin(th) - 1.0 + np.cos(th)) / th**2
    c, s = np.cos(ph), np.sin(ph)
    p = k * np.hstack([b * c, b * s, a])
    dth = k * np.hstack([db * c, db * s, da])
    dph = k * np.hstack([-b * s, b * c, np.zeros_like(a)])
    return p, dth, dph


@dataclass(frozen=True)
class _ShellLoop:
    """theta(t), phi(t) of a loop on the workspace shell (``benchmark_paths``), omega [rad/s]."""

    shape: str
    theta_c: float
    amp_theta: float
    phi_c: float
    amp_phi: float
    phase: float
    omega: float
    duration_s: float

    def angles(self, t):
        w, t = self.omega, np.atleast_1d(np.asarray(t, dtype=float))
        if self.shape == "ellipse":  # once around the axis, tilted by amp_theta
            th = self.theta_c + self.amp_theta * np.cos(w * t + self.phase)
            dth = -self.amp_theta * w * np.sin(w * t + self.phase)
            return th, dth, self.phi_c + w * t, np.full_like(t, w)
        if self.shape == "lissajous":  # a figure eight on the side of the workspace
            th = self.theta_c + self.amp_theta * np.sin(w * t + self.phase)
            dth = self.amp_theta * w * np.cos(w * t + self.phase)
            return th, dth, self.phi_c + self.amp_phi * np.sin(2 * w * t), 2 * self.amp_phi * w * np.cos(2 * w * t)
        # helix: around the axis while the bend changes by amp_theta over the path
        rate = self.amp_theta / self.duration_s
        return self.theta_c + rate * (t - self.duration_s / 2), np.full_like(t, rate), self.phi_c + w * t, \
            np.full_like(t, w)


def _loop(name: str, L: float, loop: _ShellLoop, depth: float):
    def pos(t):
        th, _, ph, _ = loop.angles(t)
        return _shell(L, th, ph, depth)[0]

    def vel(t):
        th, dth, ph, dph = loop.angles(t)
        _, p_th, p_ph = _shell(L, th, ph, depth)
        return p_th * dth[:, None] + p_ph * dph[:, None]

    return Trajectory(name, loop.duration_s, pos, vel)


def _draw_loop(robot: Robot, rng: np.random.Generator, shape: str, speed: str, level: str, name: str):
    """One loop of the benchmark's recipe (``benchmark_paths``)."""
    L = robot.total_length_m
    theta_c = rng.uniform(0.6, 1.1) if level == "high" else rng.uniform(1.4, 2.0)
    v_tip = rng.uniform(0.02, 0.06) if speed == "slow" else rng.uniform(0.15, 0.3)
    phi_c, phase, depth = rng.uniform(-np.pi, np.pi), rng.uniform(-np.pi, np.pi), rng.uniform(0.0, 0.02)
    if shape == "ellipse":
        amp_theta, amp_phi = rng.uniform(0.0, 0.35), 0.0
    elif shape == "lissajous":
        amp_theta, amp_phi = rng.uniform(0.15, 0.35), rng.uniform(0.3, 0.8)
    else:
        amp_theta, amp_phi = rng.uniform(0.4, 0.7) * rng.choice([-1.0, 1.0]), 0.0
    # speed is proportional to omega: scale a unit-rate loop to the drawn mean tip speed
    unit_turns = 1.5 if shape == "helix" else 1.0
    unit = _ShellLoop(shape, theta_c, amp_theta, phi_c, amp_phi, phase, 1.0, 2 * np.pi * unit_turns)
    v1 = np.linalg.norm(_loop("", L, unit, depth).velocity(np.linspace(0, unit.duration_s, 200)), axis=1).mean()
    omega = v_tip / v1
    period = 2 * np.pi / omega
    turns = 1.0 if speed == "slow" else float(np.ceil(6.0 / period))
    if shape == "helix":
        turns = max(turns, 1.5)
    duration = min(turns * period, MAX_SLOW_PATH_S) if speed == "slow" else turns * period
    loop = _ShellLoop(shape, theta_c, amp_theta, phi_c, amp_phi, phase, omega, float(duration))
    return _loop(name, L, loop, depth)


def _reachable(robot: Robot, traj, statics: PCCStatics, max_tension_n: float, samples: int) -> bool:
    ts = np.linspace(0.0, traj.duration_s, samples)
    p = traj.position(ts)
    L = robot.total_length_m
    if p[:, 2].min() < MIN_TIP_HEIGHT_FRACTION * L:
        return False  # a cheap screen before the inverse statics
    try:
        check_reachable(traj, statics, max_tension_n=max_tension_n, samples=samples)
    except UnreachablePathError:
        return False
    return True


BENCHMARK_PATH_SLOTS = tuple((shape, speed, level) for shape in ("ellipse", "lissajous", "helix")
                             for speed in ("slow", "fast") for level in ("high", "low"))


def benchmark_paths(robot: Robot, rng: np.random.Generator, *, slots=BENCHMARK_PATH_SLOTS, attempts: int = 6,
                    max_tension_n: float = MAX_PATH_TENSION_N, samples: int = PATH_CHECK_SAMPLES) -> list:
    """The public tracking paths of the workspace benchmark: one ``trajectories.Trajectory``
    per slot (shape, speed, level), named ``shape-speed-level``, with analytic velocities.

    Within a sensible tension budget the workspace is a thin shell: the tips of arms bent the
    same way along their length (a constant-curvature arc of length L bent by theta in
    azimuth phi: r = L (1 - cos theta) / theta, z = L sin theta / theta). Moving the tip
    inside it needs S-shapes, whose segments work against each other: at 0.8 L height, a
    point 0.05 L off the axis needs about 100-130 N on the `default` arm, against 60 N for
    the shell. So the paths are curves on that shell (scaled by 1 - depth towards the base,
    depth 0-2 %) drawn in (theta, phi):

    - ``ellipse``: once around the axis, phi = phi_0 + w t, theta = theta_c + A cos(w t + psi)
      with A 0-0.35 rad (a horizontal circle at A = 0, tilted ellipses otherwise);
    - ``lissajous``: a figure eight on one side, theta = theta_c + A sin(w t + psi) (A
      0.15-0.35 rad), phi = phi_c + B sin(2 w t) (B 0.3-0.8 rad);
    - ``helix``: around the axis while theta changes by +-0.4-0.7 rad over the path (the
      height changes by 0.1-0.3 L), at least 1.5 turns;
    - level: theta_c in 0.6-1.1 rad (``high``: z 0.82-0.94 L) or 1.4-2.0 rad (``low``:
      0.45-0.7 L), all azimuths;
    - speed: mean tip speed 0.02-0.06 m/s over one turn but at most 30 s (``slow``) or
      0.15-0.3 m/s over as many turns as fill 6 s (``fast``).

    Each draw must pass ``trajectories.check_reachable`` (``samples`` points, tensions <=
    ``max_tension_n``, 60 N as for the targets) with every sample at least 0.15 L high; a
    slot is redrawn up to ``attempts`` times and left out if no draw passes (so the list can
    be shorter than ``slots``). Same ``rng`` state, same paths.
    """
    statics = PCCStatics(robot)
    out = []
    for shape, speed, level in slots:
        for _ in range(attempts):
            traj = _draw_loop(robot, rng, shape, speed, level, f"{shape}-{speed}-{level}")
            if _reachable(robot, traj, statics, max_tension_n, samples):
                out.append(traj)
                break
    return out


# --- controllers and runs ------------------------------------------------------------------
@dataclass(frozen=True)
class ControllerSpec:
    """A controller of the benchmark: ``name``, ``tuner_factory(robot, plant_name)`` -> a fresh
    gain tuner (``control.tuners.GainTuner``), and ``params_factory(robot, plant_name)`` -> the
    MTJ parameters it runs with (some are tuned per arm and plant)."""

    name: str
    tuner_factory: Callable
    params_factory: Callable

    def params_for(self, robot: Robot, plant_name: str):
        return self.params_factory(robot, plant_name)


def _paper(name: str) -> ControllerSpec:
    return ControllerSpec(name, lambda robot, plant_name: make_tuner(name, robot.name),
                          lambda robot, plant_name: baseline_params())


def _compliance(name: str) -> ControllerSpec:
    return ControllerSpec(f"{name}-compliance",
                          lambda robot, plant_name: make_controller(name, robot.name, plant_name, law="compliance")[0],
                          lambda robot, plant_name: make_controller(name, robot.name, plant_name, law="compliance")[1])


def _drl_compliance() -> ControllerSpec:
    """The actor shipped for the robot and plant (``control.baselines.shipped_policy``), which
    must set the compliance law's gains."""
    def factory(robot, plant_name):
        tuner, params = make_controller("drl", robot.name, plant_name)
        if params.law != "compliance":
            raise ValueError(f"no compliance-law DRL actor is shipped for {robot.name!r} on the {plant_name} plant "
                             "(training/ship_policy.py --name drl_mtj_ROBOT_PLANT)")
        return tuner

    return ControllerSpec("drl-compliance", factory, lambda robot, plant_name: make_controller("drl", robot.name, plant_name)[1])


# The built-in controllers: the paper's law with its fixed, fuzzy and DRL tuners (the paper
# law's baselines and the shipped actors; named "fixed" and "fuzzy" here, as in the
# benchmark's first results, where `tdcr-twin track` calls them --law paper), and the
# compliance-normalized law with its fixed and fuzzy baselines per plant and the DRL actor
# shipped for the plant (issue 16); and the model-less peer with its Jacobian estimated online
# (control/online_jacobian.py, issue 26). Add entries to compare more.
CONTROLLER_SPECS: dict[str, ControllerSpec] = {
    "fixed": _paper("fixed"),
    "fuzzy": _paper("fuzzy"),
    "drl": _paper("drl"),
    "fixed-compliance": _compliance("fixed"),
    "fuzzy-compliance": _compliance("fuzzy"),
    "drl-compliance": _drl_compliance(),
    "online-jacobian": ControllerSpec(
        "online-jacobian", lambda robot, plant_name: make_controller("online-jacobian", robot.name, plant_name)[0],
        lambda robot, plant_name: make_controller("online-jacobian", robot.name, plant_name)[1]),
}


def _plant(robot: Robot, plant_name: str, dt_s: float, variant: PlantVariant | None = None):
    if variant is not None:
        return variant.make(robot, plant_name, dt_s=dt_s)
    if plant_name == "pcc":
        return PCCPlant(robot, dt_s=dt_s)
    if plant_name == "twin":
        return TwinPlant(robot, dt_s=dt_s)
    raise ValueError(f"plant must be 'pcc' or 'twin', got {plant_name!r}")


def _run(robot: Robot, spec: ControllerSpec, plant_name: str, preroll_timeout_s: float,
         variant: PlantVariant | None = None):
    params = spec.params_for(robot, plant_name)
    plant = _plant(robot, plant_name, params.dt_s, variant)
    straight = plant.reset().tip_m
    return straight, plant, params, lambda trajectory: track(
        build_controller(robot, params), spec.tuner_factory(robot, plant_name), plant, trajectory,
        preroll_timeout_s=preroll_timeout_s)


def _metrics_summary(m: dict) -> dict:
    return {"rmse_m": m["rmse_m"]["norm"], "max_error_m": m["max_error_m"], "tension_min_n": m["tension_min_n"],
            "tension_max_n": m["tension_max_n"], "tracked": m["tracked"], "problems": dict(m["problems"])}


def hold_run(robot: Robot, controller_spec: ControllerSpec, plant_name: str, start_m, target_m, move_s: float = 3.0,
             hold_s: float = 4.0, *, preroll_timeout_s: float = 1.0, held_tol_m: float = HELD_TOL_M,
             variant: PlantVariant | None = None) -> dict:
    """Move to ``target_m`` (3,) [m] and hold it, on a fresh ``plant_name`` plant ("pcc" or "twin";
    ``variant``: that plant as ``plants.PlantVariant`` makes it, default the nominal one).

    ``start_m`` None: from the straight arm, one minimum-jerk move of ``move_s`` then a hold
    of ``hold_s`` (``trajectories.point_to_point``). Otherwise from ``start_m`` (another
    target): the reference goes straight arm -> ``start_m`` -> target, each move followed by
    its hold, and only the last move and hold count. ``evaluation.track`` runs it with a
    pre-roll of at most ``preroll_timeout_s`` at the straight arm (where the plant starts).

    Returns (JSON-ready) final_error_m (at the end of the hold; inf if the run stopped early),
    settling_s (from the start of the counted move, the first time after which the error
    stays <= ``held_tol_m``; inf if never), held (final error <= ``held_tol_m``),
    start_error_m (distance from ``start_m`` when the counted move began; None from the
    straight arm), rmse_m, max_error_m, tension_min_n / max_n (of the counted part),
    tracked and problems (``evaluation.TrackingResult.compute_metrics`` on the counted part,
    with the whole run's pre-roll and plant failure) and wall_s.
    """
    import time

    t0 = time.perf_counter()
    target = np.asarray(target_m, dtype=float)
    straight, plant, params, run = _run(robot, controller_spec, plant_name, preroll_timeout_s, variant)
    points = [straight, target] if start_m is None else [straight, np.asarray(start_m, dtype=float), target]
    traj = point_to_point(np.array(points), move_s=move_s, dwell_s=hold_s, name="hold")
    res = run(traj)
    leg_start = (len(points) - 2) * (move_s + hold_s)
    leg = res.time_s > leg_start + 1e-9
    n_expected = int(round(traj.duration_s / plant.dt_s)) - int(round(leg_start / plant.dt_s))
    part = TrackingResult(res.time_s[leg], res.reference_m[leg], res.tip_m[leg], res.tensions_n[leg], res.gains[leg],
                          res.preroll_s, res.preroll_converged, preroll_error_m=res.preroll_error_m,
                          failure=res.failure, failed_in_preroll=res.failed_in_preroll)
    m = part.compute_metrics(params.floor_n, robot.tendons.working_limit_n)
    err = np.linalg.norm(part.reference_m - part.tip_m, axis=1)
    complete = res.failure is None and int(leg.sum()) == n_expected and n_expected > 0
    final = float(err[-1]) if complete else float("inf")
    if not complete or final > held_tol_m:
        settling = float("inf")
    else:
        bad = np.flatnonzero(err > held_tol_m)
        settling = float((part.time_s[bad[-1] + 1] if bad.size else part.time_s[0]) - leg_start)
    start_error = None
    if start_m is not None:
        before = np.flatnonzero(~leg)
        start_error = float(np.linalg.norm(res.tip_m[before[-1]] - points[1])) if before.size else float("inf")
    return {"final_error_m": final, "settling_s": settling, "held": bool(final <= held_tol_m),
            "start_error_m": start_error, **_metrics_summary(m), "wall_s": time.perf_counter() - t0}


def path_run(robot: Robot, controller_spec: ControllerSpec, plant_name: str, trajectory, *,
             preroll_timeout_s: float = 20.0, variant: PlantVariant | None = None) -> dict:
    """Track ``trajectory`` on a fresh plant (``variant`` as in ``hold_run``; ``evaluation.track``: pre-roll to the path's first
    point for at most ``preroll_timeout_s``, then the path). Returns (JSON-ready) rmse_m,
    max_error_m, tension_min_n / max_n, tracked, problems, preroll_s and wall_s."""
    import time

    t0 = time.perf_counter()
    _, _, _, run = _run(robot, controller_spec, plant_name, preroll_timeout_s, variant)
    m = run(trajectory).metrics
    return {**_metrics_summary(m), "preroll_s": m["preroll_s"], "wall_s": time.perf_counter() - t0}


# --- the workspace picture ------------------------------------------------------------------
def plot_workspace(results: list, path, *, title: str = "", vmin_mm: float = 0.1, vmax_mm: float = 100.0,
                   held_tol_m: float = HELD_TOL_M) -> None:
    """Workspace picture of hold runs: for every (controller, plant) one column with a top view
    (x-y) and a side view (radius sqrt(x^2 + y^2) against z), each target coloured by its
    worse final error of its runs (log scale ``vmin_mm``-``vmax_mm`` mm); a target held in
    every run is a circle, one missed in some run a cross (black outline). ``results``: dicts
    with controller, plant, target_m (3,), final_error_m (as from ``hold_run``) and,
    optionally, arm_length_m (for the outline of the straight arm's reach). Written to ``path``
    (PNG), with matplotlib's Agg backend."""
    import matplotlib

    from ..plots import subplots
    from matplotlib.colors import LogNorm

    groups: dict = {}
    for r in results:
        key = (r["controller"], r["plant"])
        tip = tuple(np.round(np.asarray(r["target_m"], dtype=float), 9))
        worst = groups.setdefault(key, {})
        worst[tip] = max(worst.get(tip, 0.0), float(r["final_error_m"]))
    if not groups:
        raise ValueError("no results to plot")
    length = max((r.get("arm_length_m", 0.0) for r in results), default=0.0)
    norm = LogNorm(vmin_mm, vmax_mm)
    cmap = matplotlib.colormaps["turbo"]
    ncol = len(groups)
    fig, axes = subplots(2, ncol, figsize=(3.6 * ncol + 1.2, 7.4), squeeze=False, constrained_layout=True)
    sc = None
    for j, ((ctrl, plant), worst) in enumerate(groups.items()):
        tips = np.array(list(worst.keys())).reshape(-1, 3)
        e_mm = np.clip(np.array(list(worst.values())) * 1e3, vmin_mm, vmax_mm)  # inf shown at the top
        held = np.array(list(worst.values())) <= held_tol_m
        radius = np.hypot(tips[:, 0], tips[:, 1])
        for ax, (x, y) in zip(axes[:, j], ((tips[:, 0], tips[:, 1]), (radius, tips[:, 2]))):
            if length:
                if ax is axes[0, j]:
                    th = np.linspace(0, 2 * np.pi, 200)
                    ax.plot(length * np.cos(th), length * np.sin(th), color="0.8", lw=0.8)
                else:
                    th = np.linspace(1e-3, np.pi, 200)  # same-way bends: the outer shell
                    ax.plot(length * (1 - np.cos(th)) / th, length * np.sin(th) / th, color="0.8", lw=0.8)
            sc = ax.scatter(x[held], y[held], c=e_mm[held], cmap=cmap, norm=norm, s=46, marker="o",
                            edgecolors="k", linewidths=0.4)
            ax.scatter(x[~held], y[~held], c=e_mm[~held], cmap=cmap, norm=norm, s=70, marker="X",
                       edgecolors="k", linewidths=0.6)
            ax.set_aspect("equal")
            ax.grid(alpha=0.3)
        axes[0, j].set_title(f"{ctrl} on {plant}: {int(held.sum())}/{len(held)} held")
        axes[0, j].set_xlabel("x [m]")
        axes[0, j].set_ylabel("y [m]")
        axes[1, j].set_xlabel("radius from the axis [m]")
        axes[1, j].set_ylabel("z [m]")
    cb = fig.colorbar(sc, ax=axes, shrink=0.8, label="worst final error [mm] (o held, x not held)")
    cb.ax.axhline(held_tol_m * 1e3, color="k", lw=1.2)
    if title:  # wrapped to the figure's width
        import textwrap

        fig.suptitle("\n".join(textwrap.wrap(title, width=int(11 * (3.6 * ncol + 1.2)))))
    fig.savefig(path, dpi=90)


# --- training paths -----------------------------------------------------------------------
TRAINING_SEED_OFFSET = 0x7A1  # the training stream: SeedSequence([TRAINING_SEED_OFFSET, draw from rng])
TRAINING_KINDS = ("moves", "moves+ripple", "loop")


def equilibrium_moves(robot: Robot, tension_sets, *, move_s: float, dwell_s: float, name: str = "moves",
                      statics: PCCStatics | None = None, knots: int = 21):
    """Minimum-jerk moves through the PCC equilibria of ``tension_sets`` (m, n_tendons) [N],
    each ``move_s`` long with a ``dwell_s`` dwell at its end.

    Move k follows the tips of the tensions T_k + s (T_{k+1} - T_k), s = 10 tau^3 - 15 tau^4
    + 6 tau^5 (tau the move's time fraction), tabulated at ``knots`` values of s and joined
    by a cubic spline in s: every point is an equilibrium (to the spline's error, well below
    a millimetre) with tensions between the two sets', so a move between reachable targets
    stays reachable, unlike the straight line between them, which crosses the inside of the
    workspace shell (``benchmark_paths``). Velocities: the spline's derivative times ds/dt.
    """
    from scipy.interpolate import CubicSpline

    T = np.asarray(tension_sets, dtype=float)
    if T.ndim != 2 or T.shape[1] != robot.n_tendons or len(T) < 2 or not np.all(np.isfinite(T)):
        raise ValueError(f"tension_sets must be (m >= 2, {robot.n_tendons}) finite tensions, got shape {T.shape}")
    if not (move_s > 0 and dwell_s >= 0):
        raise ValueError("move_s must be > 0 and dwell_s >= 0")
    statics = PCCStatics(robot) if statics is None else statics
    grid = np.linspace(0.0, 1.0, knots)
    splines, warm = [], None
    for a, b in zip(T[:-1], T[1:]):
        tips = []
        for s_ in grid:
            warm = statics.solve(a + s_ * (b - a), warm_start=warm)
            tips.append(warm.tip_m)
        splines.append(CubicSpline(grid, np.array(tips), axis=0))
    derivs = [sp.derivative() for sp in splines]
    period = move_s + dwell_s
    m = len(splines)

    def phase(t):
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, m * period)
        k = np.minimum((t // period).astype(int), m - 1)
        tau = np.clip((t - k * period) / move_s, 0.0, 1.0)
        return k, tau

    def pos(t):
        k, tau = phase(t)
        s_ = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
        return np.array([splines[ki](si) for ki, si in zip(k, s_)]).reshape(-1, 3)

    def vel(t):
        k, tau = phase(t)
        s_ = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
        ds = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / move_s
        return np.array([derivs[ki](si) * di for ki, si, di in zip(k, s_, ds)]).reshape(-1, 3)

    return Trajectory(name, m * period, pos, vel)


def training_paths(robot: Robot, rng: np.random.Generator, n: int, *, max_tension_n: float = MAX_PATH_TENSION_N,
                   attempts: int = 10) -> list:
    """``n`` seeded training paths for the gain searches and the gain-tuning environment:
    never eq. 15, eq. 17 or a benchmark path.

    Seeds: the paths are drawn from a generator of their own,
    ``np.random.default_rng([TRAINING_SEED_OFFSET, k])`` with ``k`` one draw from ``rng``, so
    even the generator (or seed) that made the benchmark gives other draws here. Kinds in turn:

    - ``moves``: minimum-jerk moves (``equilibrium_moves``) from the straight arm through 3-5
      workspace targets (tension sets of ``benchmark_targets``' recipe, its kinds in a random
      order), 1-3 s each with a 0.3-1.5 s dwell;
    - ``moves+ripple``: the same plus a ripple (``trajectories.with_ripple``) of 5-20 mm at
      5-20 rad/s along a random direction (the frequency content of a real task: eq. 15 has
      25 mm at 14 rad/s);
    - ``loop``: a slow loop (ellipse, figure eight or helix on the workspace shell as in
      ``benchmark_paths``, mean tip speed 0.02-0.06 m/s, either level), every other one with
      a 5-20 rad/s ripple.

    Each path passes ``trajectories.check_reachable`` (tensions <= ``max_tension_n``, a
    sample every 0.5 s, at least 24); a draw that does not is redrawn (up to ``attempts``).
    Names: ``train-K-KIND``, with ``-ripple-AMPmm-RATErad_s`` when a ripple was added.
    """
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    own = np.random.default_rng([TRAINING_SEED_OFFSET, int(rng.integers(2**63))])
    statics = PCCStatics(robot)
    out = []
    for k in range(n):
        kind = TRAINING_KINDS[k % len(TRAINING_KINDS)]
        for _ in range(attempts):
            name = f"train-{k:02d}-{kind}"
            if kind == "loop":
                shape = ("ellipse", "lissajous", "helix")[own.integers(3)]
                traj = _draw_loop(robot, own, shape, "slow", ("high", "low")[own.integers(2)], name)
                ripple = k % 2 == 0
            else:
                m = int(own.integers(3, 6))
                kinds = tuple(own.permutation(TARGET_KINDS))
                drawn = _equilibrium_targets(robot, own, m, kinds=kinds, max_tension_n=max_tension_n)
                sets = [t.tensions_n for t in drawn]
                traj = equilibrium_moves(robot, [np.zeros(robot.n_tendons), *sets], move_s=float(own.uniform(1.0, 3.0)),
                                         dwell_s=float(own.uniform(0.3, 1.5)), name=name, statics=statics)
                ripple = kind == "moves+ripple"
            if ripple:
                d = own.normal(size=3)
                amplitude, rate = float(own.uniform(0.005, 0.02)), float(own.uniform(5.0, 20.0))
                traj = with_ripple(traj, amplitude, rate, d / np.linalg.norm(d),
                                   name=f"{name}-ripple-{amplitude * 1e3:.2f}mm-{rate:.3f}rad_s")
            samples = max(PATH_CHECK_SAMPLES, int(np.ceil(traj.duration_s / 0.5)) + 1)
            if _reachable(robot, traj, statics, max_tension_n, samples):
                out.append(traj)
                break
        else:
            raise RuntimeError(f"no reachable training path of kind {kind!r} in {attempts} draws")
    return out
