"""Inverse statics: the tendon tensions that put the tip at a target, within tension bounds.

Used to check that a path lies in the workspace of a robot with a given tension budget.
The tensions are found by bounded least squares (SciPy's trust-region reflective method)
on the PCC statics: minimize |tip(T) - target|^2 + (w T / T_max)^2 with 0 <= T <= T_max.
The small weight w picks, among the tensions that reach the target, low ones (the
tendons of a segment have a common-mode tension that does not move the tip).

The least squares is local: from a poor start it ends in a local minimum short of a target
that other tensions reach. ``reach`` therefore tries several starts (a warm start from a
nearby solution, every constant-curvature shape through the target, seeded random shapes)
and stops each at the first tensions that reach the target. A refusal of a reachable
target is a bug; an acceptance is always a PCC equilibrium within the tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.optimize

from .kinematics import config_jacobian, tip_pose
from .statics import PCCStatics, StaticsResult

__all__ = ["InverseStaticsResult", "bending_candidates", "reach", "tensions_for_bending", "tensions_for_tip"]


@dataclass(frozen=True)
class InverseStaticsResult:
    """tensions_n (n_tendons,) [N], the statics solution there, and the tip error [m]."""

    tensions_n: np.ndarray
    statics: StaticsResult
    tip_error_m: float


def tensions_for_tip(
    statics: PCCStatics,
    target_m,
    *,
    max_tension_n: float,
    initial_tensions_n=None,
    warm_start: StaticsResult | None = None,
    regularization: float = 1e-4,
    stop_within_m: float | None = None,
    max_nfev: int = 200,
) -> InverseStaticsResult:
    """Tensions in [0, max_tension_n] whose equilibrium tip is closest to ``target_m`` (3,).

    ``stop_within_m``: stop at the first tensions whose tip is that close to the target (a
    feasibility test: not the lowest such tensions); ``max_nfev``: residual evaluations of
    the least squares (each a statics solve, six more per Jacobian)."""
    target = np.asarray(target_m, dtype=float)
    if target.shape != (3,) or not np.all(np.isfinite(target)):
        raise ValueError(f"target_m must be 3 finite numbers, got {target_m!r}")
    if not max_tension_n > 0:
        raise ValueError(f"max_tension_n must be > 0, got {max_tension_n}")
    n = statics.robot.n_tendons
    T0 = np.full(n, 0.05 * max_tension_n) if initial_tensions_n is None else np.asarray(initial_tensions_n, float)
    T0 = np.clip(T0, 0.0, max_tension_n)
    state = {"warm": warm_start}

    def shape(T):
        res = statics.solve(np.clip(T, 0.0, max_tension_n), warm_start=state["warm"])
        state["warm"] = res
        return res

    def residual(T):
        res = shape(T)
        if stop_within_m is not None and np.linalg.norm(res.tip_m - target) <= stop_within_m:
            raise _Reached(np.clip(T, 0.0, max_tension_n), res)
        return np.concatenate([res.tip_m - target, regularization * T / max_tension_n])

    def jacobian(T):
        # Forward differences with an absolute step (SciPy's steps are relative to T,
        # which is useless for a tension that sits at zero), pointing into the bounds.
        f0 = residual(T)
        J = np.empty((f0.size, n))
        for i in range(n):
            h = 1e-3 if T[i] + 1e-3 <= max_tension_n else -1e-3
            Ti = T.copy()
            Ti[i] += h
            J[:, i] = (residual(Ti) - f0) / h
        return J

    try:
        residual(T0)  # the start itself may reach the target
        sol = scipy.optimize.least_squares(
            residual, T0, jac=jacobian, bounds=(0.0, max_tension_n), method="trf",
            x_scale=0.1 * max_tension_n, xtol=1e-10, ftol=1e-12, gtol=1e-12, max_nfev=max_nfev,
        )
    except _Reached as hit:
        return InverseStaticsResult(hit.tensions_n, hit.statics, float(np.linalg.norm(hit.statics.tip_m - target)))
    T = np.clip(sol.x, 0.0, max_tension_n)
    res = shape(T)
    return InverseStaticsResult(T, res, float(np.linalg.norm(res.tip_m - target)))


class _Reached(Exception):
    """Raised inside the least squares of ``tensions_for_tip`` at the first tensions that reach."""

    def __init__(self, tensions_n, statics_result):
        super().__init__()
        self.tensions_n, self.statics = tensions_n, statics_result


def bending_candidates(robot, target_m, *, initial=None, tol_m: float = 1e-6) -> list[np.ndarray]:
    """Constant-curvature inverse kinematics at fixed (inextensible) arc lengths.

    Returns the distinct (K, 2) bending vectors (theta_x, theta_y) [rad] whose tip lies within
    ``tol_m`` of ``target_m``, found by least squares from several starts in the target's
    vertical plane and out of it (or from ``initial`` alone): Gauss-Newton with a 1e-3 weight
    on the bending (small bending preferred), then Newton steps onto the nearest exact
    solution. Empty when no start reaches the target.
    """
    target = np.asarray(target_m, dtype=float)
    arcs = [s.length_m for s in robot.segments]
    K = len(arcs)

    def config(th):
        return [(arcs[k], float(th[2 * k]), float(th[2 * k + 1])) for k in range(K)]

    def tip(th):
        return tip_pose(config(th))[0]

    def tip_jacobian(th):  # (3, 2 K) analytic, as Kinematics.bending_config_jacobian
        return config_jacobian(config(th), bending_only=True)[1]

    def solve(th):
        """Gauss-Newton with the 1e-3 weight on the bending (steps capped at 0.5 rad), then
        minimum-norm Newton steps onto the nearest exact solution."""
        th = th.copy()
        Jw = np.vstack([np.zeros((3, 2 * K)), 1e-3 * np.eye(2 * K)])
        for _ in range(30):
            e = tip(th) - target
            Jw[:3] = tip_jacobian(th)
            step = np.linalg.lstsq(Jw, -np.concatenate([e, 1e-3 * th]), rcond=None)[0]
            th += step * min(1.0, 0.5 / max(np.abs(step).max(), 1e-300))
            if np.abs(step).max() < 1e-9:
                break
        for _ in range(20):
            e = target - tip(th)
            if np.linalg.norm(e) < 1e-13:
                break
            th += np.linalg.pinv(tip_jacobian(th)) @ e
        return th

    if initial is not None:
        starts = [np.asarray(initial, dtype=float).reshape(-1)]
    else:
        phi = np.arctan2(target[1], target[0])
        d = np.array([np.cos(phi), np.sin(phi)])
        starts = [np.resize(np.concatenate([a * d, b * d]), 2 * K)
                  for a in (0.3, 1.0, -0.5, -1.0) for b in (0.5, -1.5, -3.0, 2.0)]
        # Out of the target's plane: the proximal segment bent to one side, the distal one back.
        for side in (np.pi / 2, -np.pi / 2):
            u = np.array([np.cos(phi + side), np.sin(phi + side)])
            starts += [np.resize(np.concatenate([a * d + c * u, b * d - 2 * c * u]), 2 * K)
                       for a, b in ((0.5, 1.0), (-0.5, 2.0)) for c in (0.5, 1.0)]
    found: list[np.ndarray] = []
    for th0 in starts:
        x = solve(th0)
        new = not any(np.allclose(x, f.reshape(-1), atol=1e-4) for f in found)
        if np.linalg.norm(tip(x) - target) <= tol_m and new:
            found.append(x.reshape(K, 2))
    return found


def tensions_for_bending(robot, bending) -> np.ndarray:
    """Pure-moment estimate of the tensions (n_tendons,) [N] that give segment bending (K, 2) [rad].

    Each tendon pulls a moment T (-y_i, x_i) about its hole (x_i, y_i); segment k carries
    the moments of its own tendons and of all more distal ones, and E I theta_k / s_k must
    equal that sum. Non-negative tensions by NNLS, segment by segment from the tip.
    Gravity and the rotation between segments are ignored: a starting guess only.
    """
    ei = robot.backbone.bending_stiffness_nm2
    holes = robot.tendon_holes_m[:, :2]
    seg = robot.tendon_segment
    T = np.zeros(robot.n_tendons)
    carried = np.zeros(2)
    for k in range(robot.n_segments - 1, -1, -1):
        need = ei * np.asarray(bending[k]) / robot.segments[k].length_m - carried
        idx = np.flatnonzero(seg == k)
        T[idx], _ = scipy.optimize.nnls(holes[idx].T, need)
        carried = carried + holes[idx].T @ T[idx]
    return T


def _random_starts(robot, rng: np.random.Generator, n: int, max_tension_n: float) -> list[np.ndarray]:
    """``n`` seeded starting tensions: pure-moment tensions of random bends (0-1.5 rad per
    segment, each its own azimuth), every other one of a single random tendon."""
    out = []
    for k in range(n):
        if k % 2:
            T = np.zeros(robot.n_tendons)
            T[rng.integers(robot.n_tendons)] = rng.uniform(0.05, 0.5) * max_tension_n
        else:
            theta, phi = rng.uniform(0.0, 1.5, robot.n_segments), rng.uniform(-np.pi, np.pi, robot.n_segments)
            T = tensions_for_bending(robot, np.column_stack([theta * np.cos(phi), theta * np.sin(phi)]))
        out.append(np.clip(T, 0.0, max_tension_n))
    return out


def reach(statics: PCCStatics, target_m, *, max_tension_n: float, tol_m: float = 1e-4, initial_tensions_n=None,
          warm_start: StaticsResult | None = None, rng: np.random.Generator | None = None, n_random: int = 6,
          max_nfev: int = 60, lowest: bool = False) -> InverseStaticsResult | None:
    """Tensions within [0, max_tension_n] that put the tip at ``target_m`` (3,) [m], or None.

    Starts, in this order, until one reaches the target within ``tol_m``:

    1. ``initial_tensions_n`` (with the statics ``warm_start``), if given: the continuation
       along a path (``trajectories.check_reachable`` passes the previous sample's solution);
    2. the pure-moment tensions (``tensions_for_bending``) of every constant-curvature shape
       through the target (``bending_candidates``: in-plane and out-of-plane bends, S-shapes),
       lowest estimate first, those above 1.5 ``max_tension_n`` left out;
    3. ``n_random`` seeded random starts (``rng``, default ``np.random.default_rng(0)`` anew
       each call, so the answer depends on the target only).

    Each start runs the bounded least squares of ``tensions_for_tip`` for at most ``max_nfev``
    evaluations and stops at the first tensions that reach (so the result is feasible, not
    the lowest); ``lowest=True`` then polishes it to the lowest tensions near it (the
    regularized optimum, as a tension budget needs). A target farther from the base than the
    arm is long is refused at once. None means no start reached: for a point near the edge of
    the workspace that is possible although some tensions reach it, so treat a refusal there
    with care; an acceptance is a PCC equilibrium within ``tol_m``.
    """
    robot = statics.robot
    target = np.asarray(target_m, dtype=float)
    if target.shape != (3,) or not np.all(np.isfinite(target)):
        raise ValueError(f"target_m must be 3 finite numbers, got {target_m!r}")
    if np.linalg.norm(target) > robot.total_length_m + tol_m:
        return None  # the PCC arm is inextensible: its tip is never farther than its length
    kw = {"max_tension_n": max_tension_n, "stop_within_m": tol_m, "max_nfev": max_nfev}

    def attempt(T0, warm=None):
        try:
            out = tensions_for_tip(statics, target, initial_tensions_n=T0, warm_start=warm, **kw)
        except Exception:  # a start that buckles or diverges is just a bad start
            return None
        return out if out.tip_error_m <= tol_m else None

    def finish(out):
        if not lowest:
            return out
        try:
            polished = tensions_for_tip(statics, target, max_tension_n=max_tension_n,
                                        initial_tensions_n=out.tensions_n, warm_start=out.statics)
        except Exception:
            return out
        return polished if polished.tip_error_m <= tol_m else out

    if initial_tensions_n is not None:
        out = attempt(np.asarray(initial_tensions_n, dtype=float), warm_start)
        if out is not None:
            return finish(out)
    candidates = sorted((tensions_for_bending(robot, th) for th in bending_candidates(robot, target)),
                        key=lambda T: T.max())
    for T0 in candidates:
        if T0.max() > 1.5 * max_tension_n:
            break
        out = attempt(T0)
        if out is not None:
            return finish(out)
    rng = np.random.default_rng(0) if rng is None else rng
    for T0 in _random_starts(robot, rng, n_random, max_tension_n):
        out = attempt(T0)
        if out is not None:
            return finish(out)
    return None
