"""Quasi-static replay of measured tendon displacements on three models, and their identification.

Position input (all models): the rest length of tendon i is its straight length minus the
commanded displacement plus an offset (a pretension or slack the real rig had)::

    L_rest_i = L_straight_i - d_i + delta_i                                            (P)

Models of the tip for one row (``replay_tips``):

- ``pcc_kinematic``: constant-curvature kinematics with the tendon lengths L = L_rest, taken
  literally (``Kinematics.tip``): three lengths per segment fix its arc length and bending,
  so a released (slack) tendon is read as a stretched segment.
- ``pcc_spring``: PCC with an inextensible backbone (arc lengths fixed) and elastic tendons
  that can go slack: the configuration minimizes (gravity left out)::

      E(theta) = sum_k c EI / (2 s_k) |theta_k|^2 + sum_i k / 2 max(0, l_i(theta) - L_rest_i)^2
      l_i(theta) = sum_{k <= seg(i)} [ s_k - r_i (theta_x_k cos a_i + theta_y_k sin a_i) ]   (eq. 1 of kinematics)

  with c the bending-stiffness scale and k the series (tendon) stiffness. E is convex and
  piecewise quadratic; it is minimized by a semi-smooth Newton iteration on the set of taut
  tendons, warm-started from the previous row (no reset between rows).
- ``twin``: the MuJoCo twin with series-spring actuators (``Twin.use_series_actuators``),
  rest lengths (P), settled per row, no reset between rows.

The measured point is a marker beyond the tip: model tip = p_tip + R_tip (0, 0, e) +
m, with e the extension along the tip axis and m a constant offset in the base frame (the
README: about 8 mm along world z; a constant offset drops out of the offset-removed score).

``fit_replay`` fits selected entries of ``ReplayParameters`` by SciPy least squares on the
offset-removed tip error of a recording.
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import asdict, dataclass, field, replace

import numpy as np
import scipy.optimize

from ..pcc.kinematics import Kinematics, tip_pose
from ..robot import Robot, from_dict, to_dict
from .measured import Recording, TipScore, tip_rmse

__all__ = ["ReplayParameters", "IdentificationResult", "MODELS", "fit_replay", "play", "replay_tips", "robot_with_angles",
           "score_replay"]

MODELS = ("pcc_kinematic", "pcc_spring", "twin")


@dataclass(frozen=True)
class ReplayParameters:
    """The uncertain parameters of a replay.

    length_offsets_m: (n_tendons,) delta_i in (P) [m]; negative = pretension.
    angle_offsets_deg: (n_segments,) rotation of each segment's tendon pattern about z [deg].
    tendon_angle_offsets_deg: (n_tendons,) further offset of each tendon's angle [deg] (the
        routing holes of a real robot are not where the drawing puts them).
    stiffness_scale: factor on the backbone's bending stiffness E I [-].
    series_stiffness_n_m: tendon (series spring) stiffness k [N/m] (README: about 7000).
    tip_extension_m: marker distance beyond the tip disk along the tip axis [m].
    marker_offset_m: (3,) constant marker offset in the base frame [m].
    gravity_m_s2: (3,) gravity for the twin [m/s^2] (the PCC models have none).
    series_damping_time_s: series damping c / k of the twin's tendons [s] (numerics only).
    backlash_m: (n_segments,) full width w of a play (backlash) operator on the displacements of
        each segment's tendons [m] (``play``); 0 = none.
    displacement_gains: (n_tendons,) factor on each commanded displacement (pulley radius,
        transmission) [-]: d_i -> g_i d_i before (P).
    segment_stiffness_scales: (n_segments,) further factor on E I per segment [-].
    """

    length_offsets_m: tuple[float, ...] = (0.0,) * 9
    angle_offsets_deg: tuple[float, ...] = (0.0,) * 3
    tendon_angle_offsets_deg: tuple[float, ...] = (0.0,) * 9
    stiffness_scale: float = 1.0
    series_stiffness_n_m: float = 7000.0
    tip_extension_m: float = 0.0
    marker_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.008)
    gravity_m_s2: tuple[float, float, float] = (0.0, 0.0, -9.81)
    series_damping_time_s: float = 0.05
    backlash_m: tuple[float, ...] = (0.0,) * 3
    displacement_gains: tuple[float, ...] = (1.0,) * 9
    segment_stiffness_scales: tuple[float, ...] = (1.0,) * 3

    def __post_init__(self):
        for name in ("length_offsets_m", "angle_offsets_deg", "tendon_angle_offsets_deg", "marker_offset_m",
                     "gravity_m_s2", "backlash_m",
                     "displacement_gains", "segment_stiffness_scales"):
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))
        for name in ("stiffness_scale", "series_stiffness_n_m", "series_damping_time_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if any(not (math.isfinite(w) and w >= 0) for w in self.backlash_m):
            raise ValueError(f"backlash_m must be finite and >= 0, got {self.backlash_m}")
        if len(self.marker_offset_m) != 3 or len(self.gravity_m_s2) != 3:
            raise ValueError("marker_offset_m and gravity_m_s2 need three components")

    def as_dict(self) -> dict:
        return asdict(self)


def robot_with_angles(robot: Robot, angle_offsets_deg, tendon_angle_offsets_deg=None) -> Robot:
    """A copy of ``robot`` with every segment's tendon angles rotated by its offset [deg] and,
    if given, each tendon's angle moved by its own offset (n_tendons,) [deg]."""
    off = np.broadcast_to(np.asarray(angle_offsets_deg, dtype=float), (robot.n_segments,))
    per = np.zeros(robot.n_tendons) if tendon_angle_offsets_deg is None else np.asarray(tendon_angle_offsets_deg, float)
    d = to_dict(robot)
    i = 0
    for seg, o in zip(d["segments"], off, strict=True):
        n = len(seg["tendon_angles_deg"])
        seg["tendon_angles_deg"] = [a + float(o) + float(t) for a, t in zip(seg["tendon_angles_deg"], per[i: i + n],
                                                                            strict=True)]
        i += n
    return from_dict(d)


def _robot_of(robot: Robot, params: "ReplayParameters") -> Robot:
    return robot_with_angles(robot, params.angle_offsets_deg, params.tendon_angle_offsets_deg)


def _check(robot: Robot, params: ReplayParameters, displacements_m) -> np.ndarray:
    d = np.asarray(displacements_m, dtype=float)
    if d.ndim != 2 or d.shape[1] != robot.n_tendons:
        raise ValueError(f"expected (n, {robot.n_tendons}) displacements, got shape {d.shape}")
    if len(params.length_offsets_m) != robot.n_tendons or len(params.angle_offsets_deg) != robot.n_segments:
        raise ValueError(f"parameters have {len(params.length_offsets_m)} length offsets and "
                         f"{len(params.angle_offsets_deg)} angle offsets; the robot has {robot.n_tendons} "
                         f"tendons and {robot.n_segments} segments")
    if len(params.tendon_angle_offsets_deg) != robot.n_tendons:
        raise ValueError(f"tendon_angle_offsets_deg needs {robot.n_tendons} offsets (one per tendon), got "
                         f"{len(params.tendon_angle_offsets_deg)}")
    if len(params.backlash_m) != robot.n_segments:
        raise ValueError(f"backlash_m needs {robot.n_segments} widths (one per segment), got {params.backlash_m}")
    if len(params.displacement_gains) != robot.n_tendons or len(params.segment_stiffness_scales) != robot.n_segments:
        raise ValueError("displacement_gains needs one factor per tendon, segment_stiffness_scales one per segment")
    if any(not (math.isfinite(s) and s > 0) for s in params.segment_stiffness_scales):
        raise ValueError(f"segment_stiffness_scales must be > 0, got {params.segment_stiffness_scales}")
    d = d * np.asarray(params.displacement_gains)[None, :]
    return play(d, np.asarray(params.backlash_m)[robot.tendon_segment])


def play(displacements_m, widths_m, initial=None) -> np.ndarray:
    """Play (backlash) operator, row by row from ``initial`` (default: rest, 0): the output
    follows the input only once the input has moved more than w/2 from it::

        y_n = clip(y_{n-1}, d_n - w/2, d_n + w/2),   y_{-1} = initial

    displacements_m (n, m), widths_m (m,) or a scalar, in the same unit -> (n, m)."""
    d = np.asarray(displacements_m, dtype=float)
    h = 0.5 * np.broadcast_to(np.asarray(widths_m, dtype=float), d.shape[1:])
    if not np.any(h):
        return d
    out = np.empty_like(d)
    y = np.zeros(d.shape[1]) if initial is None else np.array(initial, dtype=float)
    for n, row in enumerate(d):
        y = np.clip(y, row - h, row + h)
        out[n] = y
    return out


def _marker(p, R, params: ReplayParameters) -> np.ndarray:
    return p + R[:, 2] * params.tip_extension_m + np.asarray(params.marker_offset_m)


# --- pcc_kinematic --------------------------------------------------------------------------
def _pcc_kinematic(robot: Robot, d: np.ndarray, params: ReplayParameters) -> np.ndarray:
    kin = Kinematics(_robot_of(robot, params))
    rest = kin.straight_lengths_m[None, :] - d + np.asarray(params.length_offsets_m)[None, :]
    out = np.empty((len(d), 3))
    for n, L in enumerate(rest):
        p, R = tip_pose(kin.config_from_lengths(L))
        out[n] = _marker(p, R, params)
    return out


# --- pcc_spring -----------------------------------------------------------------------------
class _SpringPCC:
    """Minimizer of E(theta) in the module docstring for one robot and parameter set."""

    def __init__(self, robot: Robot, params: ReplayParameters):
        r = _robot_of(robot, params)
        K, n = r.n_segments, r.n_tendons
        seg, rad, ang = r.tendon_segment, r.tendon_radii_m, r.tendon_angles_rad
        A = np.zeros((n, 2 * K))  # l_i = l0_i - (A x)_i, x = (tx_1, ty_1, ..., tx_K, ty_K)
        for i in range(n):
            for k in range(seg[i] + 1):
                A[i, 2 * k: 2 * k + 2] = rad[i] * math.cos(ang[i]), rad[i] * math.sin(ang[i])
        self.A = A
        self.s = np.array([sg.length_m for sg in r.segments])
        ei = robot.backbone.bending_stiffness_nm2 * params.stiffness_scale
        self.H = np.diag(np.repeat(ei * np.asarray(params.segment_stiffness_scales) / self.s, 2))
        self.k = params.series_stiffness_n_m
        self.offsets = np.asarray(params.length_offsets_m)

    def solve(self, d: np.ndarray, x0: np.ndarray) -> np.ndarray:
        """Bending x (2K,) at displacement d (n,) [m]; stretch of tendon i is (b - A x)_i, b = d - delta."""
        A, H, k = self.A, self.H, self.k
        b = d - self.offsets
        x = x0.copy()
        active = (b - A @ x) > 0
        for _ in range(60):
            Aa = A[active]
            x_new = np.linalg.solve(H + k * Aa.T @ Aa, k * Aa.T @ b[active])
            new_active = (b - A @ x_new) > 0
            if np.array_equal(new_active, active):
                return x_new
            # Semi-smooth Newton may cycle on a piecewise-quadratic function: damp the step
            # with a backtracking line search on E.
            t = 1.0
            e0 = self.energy(x, b)
            while t > 1e-6 and self.energy(x + t * (x_new - x), b) > e0:
                t *= 0.5
            x = x + t * (x_new - x)
            active = (b - A @ x) > 0
        return x

    def energy(self, x, b) -> float:
        e = np.maximum(b - self.A @ x, 0.0)
        return 0.5 * float(x @ self.H @ x) + 0.5 * self.k * float(e @ e)

    def config(self, x: np.ndarray) -> np.ndarray:
        return np.column_stack([self.s, x.reshape(-1, 2)])


def _pcc_spring(robot: Robot, d: np.ndarray, params: ReplayParameters) -> np.ndarray:
    model = _SpringPCC(robot, params)
    x = np.zeros(2 * robot.n_segments)
    out = np.empty((len(d), 3))
    for n, row in enumerate(d):
        x = model.solve(row, x)
        p, R = tip_pose(model.config(x))
        out[n] = _marker(p, R, params)
    return out


# --- twin -----------------------------------------------------------------------------------
def _twin(robot: Robot, d: np.ndarray, params: ReplayParameters, *, tol_m_s: float, max_time_s: float,
          twin_options, stats) -> np.ndarray:
    from ..sim.model import ModelOptions
    from ..sim.twin import Twin

    twin = Twin(_robot_of(robot, params), twin_options or ModelOptions())
    k = params.series_stiffness_n_m
    twin.use_series_actuators(k, k * params.series_damping_time_s)
    # Damping scaled with the stiffness keeps the creep time constant d / k of every joint
    # (equilibria do not depend on it): a stiffer backbone with nominal damping oscillates at
    # the model's timestep and never settles.
    twin.set_parameters(stiffness_scale=params.stiffness_scale, damping_scale=params.stiffness_scale)
    seg_scales = np.asarray(params.segment_stiffness_scales)
    if np.any(seg_scales != 1.0):  # per segment, on the joints of links link_s{k}_..
        names = twin.physics.named.model.jnt_stiffness.axes.row.names
        for j, name in enumerate(names):
            m = re.match(r"link_s(\d+)_", name or "")
            if m:
                twin.physics.model.jnt_stiffness[j] *= seg_scales[int(m.group(1)) - 1]
                twin.physics.model.dof_damping[twin.physics.model.jnt_dofadr[j]] *= seg_scales[int(m.group(1)) - 1]
    twin.set_gravity(params.gravity_m_s2)
    straight = twin.tendon_lengths()
    offsets = np.asarray(params.length_offsets_m)
    out = np.empty((len(d), 3))
    unsettled = 0
    for n, row in enumerate(d):
        twin.set_rest_lengths(straight - row + offsets)
        unsettled += not twin.settle(tol_m_s=tol_m_s, max_time_s=max_time_s).converged
        out[n] = _marker(twin.tip_position(), twin.disk_rotations()[-1], params)
    if stats is not None:
        stats["unsettled_rows"] = stats.get("unsettled_rows", 0) + unsettled
        stats["rows"] = stats.get("rows", 0) + len(d)
    return out


def replay_tips(robot: Robot, displacements_m, params: ReplayParameters = ReplayParameters(), model: str = "twin",
                *, tol_m_s: float = 2e-4, max_time_s: float = 3.0, twin_options=None,
                stats: dict | None = None) -> np.ndarray:
    """Replay the rows of ``displacements_m`` (n, n_tendons) [m] in order, no reset between
    rows; returns the model's marker positions (n, 3) [m]. ``model``: one of ``MODELS``.
    ``tol_m_s``/``max_time_s``: the twin's settle criterion per row; ``stats`` (a dict), if
    given, accumulates ``rows`` and ``unsettled_rows`` (rows the twin did not settle in time)."""
    d = _check(robot, params, displacements_m)
    if model == "pcc_kinematic":
        return _pcc_kinematic(robot, d, params)
    if model == "pcc_spring":
        return _pcc_spring(robot, d, params)
    if model == "twin":
        return _twin(robot, d, params, tol_m_s=tol_m_s, max_time_s=max_time_s, twin_options=twin_options,
                     stats=stats)
    raise ValueError(f"unknown model {model!r}; choose from {MODELS}")


def score_replay(robot: Robot, rec: Recording, params: ReplayParameters, model: str, **kw) -> TipScore:
    """Replay ``rec`` and score it (``tip_rmse``) against its measured tips."""
    return tip_rmse(replay_tips(robot, rec.displacements_m, params, model, **kw), rec.tip_m, robot.total_length_m)


# --- identification -------------------------------------------------------------------------
# Free parameters, by name -> (getter, setter) on the vector of a ReplayParameters.
_SCALAR = ("stiffness_scale", "series_stiffness_n_m", "tip_extension_m")
_LOG = ("stiffness_scale", "series_stiffness_n_m")  # fitted as log: stay positive
_VECTOR = ("length_offsets_m", "angle_offsets_deg", "tendon_angle_offsets_deg", "gravity_m_s2", "backlash_m",
           "displacement_gains",
           "segment_stiffness_scales")


def _unpack(names, x, base: ReplayParameters) -> ReplayParameters:
    upd, i = {}, 0
    for name in names:
        if name in _SCALAR:
            upd[name] = float(math.exp(x[i]) if name in _LOG else x[i])
            i += 1
        else:
            n = len(getattr(base, name))
            upd[name] = tuple(float(v) for v in x[i: i + n])
            i += n
    return replace(base, **upd)


def _pack(names, p: ReplayParameters) -> np.ndarray:
    out = []
    for name in names:
        v = getattr(p, name)
        if name in _SCALAR:
            out.append(math.log(v) if name in _LOG else v)
        elif name in _VECTOR:
            out.extend(v)
        else:
            raise ValueError(f"cannot identify {name!r}; choose from {list(_SCALAR) + list(_VECTOR)}")
    return np.array(out, dtype=float)


# Scales of one unit of each fitted coordinate (least_squares x_scale).
_X_SCALE = {"stiffness_scale": 0.3, "series_stiffness_n_m": 0.3, "tip_extension_m": 0.005,
            "length_offsets_m": 5e-4, "angle_offsets_deg": 5.0, "tendon_angle_offsets_deg": 5.0, "gravity_m_s2": 3.0,
            "backlash_m": 5e-4,
            "displacement_gains": 0.1, "segment_stiffness_scales": 0.3}


@dataclass
class IdentificationResult:
    """params: the identified parameters; before/after: offset-removed score on the fitting rows;
    nfev: model replays; wall_s: time [s]; frame_offset_m: mean(measured - model) on the
    fitting rows, to add to the model for raw comparisons on other data."""

    params: ReplayParameters
    before: TipScore
    after: TipScore
    nfev: int
    wall_s: float
    frame_offset_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    success: bool = True
    message: str = ""


def fit_replay(robot: Robot, rec: Recording, names, start: ReplayParameters = ReplayParameters(),
             model: str = "pcc_spring", *, max_nfev: int = 200, bounds: dict | None = None,
             diff_step: float | None = None, **replay_kw) -> IdentificationResult:
    """Least-squares fit of the parameters ``names`` on ``rec``::

        min_p  sum_rows |x_model(p) - x_measured - mean offset(p)|^2

    (the offset-removed tip error, the publishers' score). ``bounds``: optional
    {name: (low, high)} in the parameter's own units (log-fitted ones: in their units too).
    """
    names = tuple(names)
    x0 = _pack(names, start)
    scale = np.concatenate([np.full(len(np.atleast_1d(getattr(start, n))), _X_SCALE[n]) for n in names])
    lo, hi = np.full_like(x0, -np.inf), np.full_like(x0, np.inf)
    i = 0
    for n in names:
        m = len(np.atleast_1d(getattr(start, n)))
        if bounds and n in bounds:
            b0, b1 = bounds[n]
            lo[i: i + m] = math.log(b0) if n in _LOG else b0
            hi[i: i + m] = math.log(b1) if n in _LOG else b1
        i += m
    x0 = np.clip(x0, lo + 1e-12, hi - 1e-12)
    # Fitted in units of ``scale`` around the start (z = (x - x0) / scale), so that SciPy's
    # finite-difference step (relative, at least diff_step) is diff_step scale.
    zlo, zhi = (lo - x0) / scale, (hi - x0) / scale

    def residuals(z):
        tips = replay_tips(robot, rec.displacements_m, _unpack(names, x0 + z * scale, start), model, **replay_kw)
        e = tips - rec.tip_m
        return (e - e.mean(axis=0)).ravel()

    t0 = time.perf_counter()
    before = score_replay(robot, rec, start, model, **replay_kw)
    sol = scipy.optimize.least_squares(residuals, np.zeros_like(x0), bounds=(zlo, zhi), max_nfev=max_nfev,
                                       diff_step=diff_step if diff_step else (1e-3 if model != "twin" else 0.1))
    sol.x = x0 + sol.x * scale
    p = _unpack(names, sol.x, start)
    after = score_replay(robot, rec, p, model, **replay_kw)
    return IdentificationResult(p, before, after, int(sol.nfev), time.perf_counter() - t0,
                                frame_offset_m=-after.offset_m, success=bool(sol.success), message=str(sol.message))
