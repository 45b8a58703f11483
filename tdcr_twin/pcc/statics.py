"""PCC statics (CCsub of Rao et al. 2021): tendon tensions -> backbone shape.

Every subsegment j (from disk j-1 to disk j, length l_j) is a circular arc with curvature
vector ``(beta_j, gamma_j) = kappa_j (cos phi_j, sin phi_j)`` [1/m]; there are 2 N
unknowns for N subsegments (no twist: the backbone is taken as torsionally rigid, so
the torsion component of the moment balance is carried by the backbone and not solved).

Loads, all in the base frame (Rao et al. 2021, eqs. 30-33 and 44-47):

- tendon i runs straight from hole to hole; on disk j it pulls with tension T_i along the
  unit vectors towards its hole on disk j-1 and (if it goes on) on disk j+1. On a disk it
  passes through, only the part in the disk plane acts (the tendon slides freely through
  the hole, eq. 58); on the disk where it ends the whole vector acts;
- the weight of disk j at its centre, the weight of subsegment j's backbone at the arc's
  centroid, and an optional external force and moment at the tip.

Moment balance: the internal moment at the start of subsegment j, O_{j-1}, is the moment
about O_{j-1} of every load on disks j..N and on subsegments j..N. In the frame of disk j-1
the constitutive law (eq. 42-43) asks::

    E I (-gamma_j, beta_j) = (G_{j-1}^T M_j)_{x, y}                                     (R)

(the curvature vector of the arc in body axes is (-gamma, beta, 0)). The 2 N residuals (R)
are driven to zero by a damped quasi-Newton method: a finite-difference Jacobian,
evaluated for all 2 N perturbations in one vectorized pass, kept current between
evaluations by Broyden's rank-one update; warm solves start from the previous solve's
inverse Jacobian and recompute it only when convergence slows. If Newton fails, SciPy's Levenberg-Marquardt takes over; if that fails too,
``StaticsConvergenceError`` is raised.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.optimize

from ..robot import Robot
from .kinematics import arc_functions_array

__all__ = ["PCCStatics", "StaticsConvergenceError", "StaticsResult", "solve_statics"]


def _arc_rotations(a, b, u, v) -> np.ndarray:
    """Batched R = I + A K + B K^2 (kinematics.segment_transform) for bending components u, v."""
    R = np.empty(u.shape + (3, 3))
    R[..., 0, 0] = 1.0 - b * u * u
    R[..., 0, 1] = R[..., 1, 0] = -b * u * v
    R[..., 0, 2] = a * u
    R[..., 1, 1] = 1.0 - b * v * v
    R[..., 1, 2] = a * v
    R[..., 2, 0] = -a * u
    R[..., 2, 1] = -a * v
    R[..., 2, 2] = 1.0 - b * (u * u + v * v)
    return R


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (np.cross is slow on many small arrays)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


class StaticsConvergenceError(RuntimeError):
    """The moment balance could not be solved to the requested tolerance."""


@dataclass(frozen=True)
class StaticsResult:
    """Equilibrium shape of the arm.

    curvature: (N, 2) curvature vector (beta, gamma) of every subsegment [1/m].
    disk_positions_m: (N + 1, 3) disk centres, base disk first [m].
    disk_rotations: (N + 1, 3, 3) disk frames (columns: disk x, y, normal) in the base frame.
    tip_m: (3,) centre of the last disk [m].
    tendon_lengths_m: (n_tendons,) length of each tendon from the base disk to its end disk,
        along its straight hole-to-hole pieces [m].
    tensions_n: (n_tendons,) the tensions that were applied [N].
    residual_nm: largest absolute moment residual [N m].
    iterations: Newton (or Levenberg-Marquardt) iterations used.
    """

    curvature: np.ndarray
    disk_positions_m: np.ndarray
    disk_rotations: np.ndarray
    tip_m: np.ndarray
    tendon_lengths_m: np.ndarray
    tensions_n: np.ndarray
    residual_nm: float
    iterations: int


class PCCStatics:
    """Solver of the PCC statics of one robot.

    ``tol_nm``: convergence tolerance on the largest moment residual [N m].
    ``max_iter``: quasi-Newton iterations before the Levenberg-Marquardt fallback.
    ``fallback``: whether to try Levenberg-Marquardt when quasi-Newton fails.
    ``moment_point``: where each subsegment's moment balance is written. "start" (the
        default) is Rao et al.'s CCsub, the paper's plant: at the subsegment's first disk.
        "mid" writes it at the arc's midpoint, in the midpoint frame: second-order accurate
        under distributed loads, and it sees the growth of a tendon's lever arm between
        disks (the arc bulges away from the straight tendon by l theta / 8 at the middle).
        "simpson" averages the body-frame moment over the arc, (start + 4 mid + end) / 6:
        also second order, and it sees the rod's mean bulge, l theta / 12, so a chain of
        many links converges to it.
    """

    def __init__(self, robot: Robot, *, tol_nm: float = 1e-10, max_iter: int = 40, fallback: bool = True,
                 moment_point: str = "start"):
        if moment_point not in ("start", "mid", "simpson"):
            raise ValueError(f"moment_point must be 'start', 'mid' or 'simpson', got {moment_point!r}")
        self.moment_point = moment_point
        if not tol_nm > 0:
            raise ValueError(f"tol_nm must be > 0, got {tol_nm}")
        self.robot = robot
        self.tol_nm = float(tol_nm)
        self.max_iter = int(max_iter)
        self.fallback = bool(fallback)
        self.n = robot.n_disks
        self.ei = robot.backbone.bending_stiffness_nm2
        self.l = robot.subsegment_lengths_m  # (N,)
        self.holes = robot.tendon_holes_m  # (T, 3)
        ends = robot.tendon_end_disk  # (T,) 1-based disk index
        disk_idx = np.arange(1, self.n + 1)[:, None]  # (N, 1)
        # reaches[j, i]: tendon i reaches disk j+1; passes[j, i]: it goes on beyond it.
        self.reaches = disk_idx <= ends[None, :]
        self.passes = disk_idx < ends[None, :]
        self.disk_mass = robot.disk.mass_kg
        self.sub_mass = robot.backbone.linear_mass_kg_m * self.l  # (N,)
        self._jinv = None  # inverse residual Jacobian of the last solve, for warm solves

    # --- the residual --------------------------------------------------------------------
    def _frames(self, x: np.ndarray):
        """Batched disk frames for curvatures x (B, 2N): G (B, N+1, 3, 3), o (B, N+1, 3),
        and subsegment centroids c (B, N, 3), all in the base frame."""
        B, n = x.shape[0], self.n
        kv = x.reshape(B, n, 2)
        u, v = kv[..., 0] * self.l, kv[..., 1] * self.l  # bending angle components
        a, b, c = arc_functions_array(u * u + v * v)
        R = _arc_rotations(a, b, u, v)
        p = np.stack([b * u, b * v, a], axis=-1) * self.l[:, None]
        cl = np.stack([c * u, c * v, b], axis=-1) * self.l[:, None]
        # Disk orientations G_j = R_1 ... R_j by a parallel prefix product (log2 N matmuls).
        P = R
        d = 1
        while d < n:
            P = np.concatenate([P[:, :d], P[:, :-d] @ P[:, d:]], axis=1)
            d *= 2
        G = np.concatenate([np.broadcast_to(np.eye(3), (B, 1, 3, 3)), P], axis=1)
        Gprev = G[:, :-1]
        o = np.zeros((B, n + 1, 3))
        np.cumsum(np.einsum("bjkl,bjl->bjk", Gprev, p), axis=1, out=o[:, 1:])
        cen = o[:, :-1] + np.einsum("bjkl,bjl->bjk", Gprev, cl)
        if self.moment_point == "start":
            return G, o, cen, None
        # (the "mid" and "simpson" balances need the subsegment midpoints)
        # The half arc (l/2, u/2, v/2): its end is the subsegment's midpoint; the centroid
        # of the distal half follows from the whole arc's and the proximal half's.
        a2, b2, c2 = arc_functions_array((u * u + v * v) / 4)
        uh, vh = u / 2, v / 2
        Rh = _arc_rotations(a2, b2, uh, vh)
        half = self.l[:, None] / 2
        mid = o[:, :-1] + np.einsum("bjkl,bjl->bjk", Gprev, np.stack([b2 * uh, b2 * vh, a2], axis=-1) * half)
        prox = o[:, :-1] + np.einsum("bjkl,bjl->bjk", Gprev, np.stack([c2 * uh, c2 * vh, b2], axis=-1) * half)
        return G, o, cen, (mid, Gprev @ Rh, 2.0 * cen - prox)

    def _residual(self, x, tensions, gravity, f_tip, m_tip):
        """(B, 2N) curvatures -> (B, 2N) moment residuals (R) [N m], plus the frames."""
        G, o, cen, halves = self._frames(x)
        H = o[:, :, None, :] + np.einsum("bjkl,tl->bjtk", G, self.holes)  # (B, N+1, T, 3)
        seg = H[:, :-1] - H[:, 1:]  # piece from hole on disk j towards disk j-1, (B, N, T, 3)
        down = seg / np.linalg.norm(seg, axis=-1, keepdims=True)
        up = np.zeros_like(down)
        up[:, :-1] = -down[:, 1:]
        F = tensions[None, None, :, None] * (
            down * self.reaches[None, :, :, None] + up * self.passes[None, :, :, None]
        )
        normal = G[:, 1:, :, 2]  # (B, N, 3) disk normals
        along = np.einsum("bjtk,bjk->bjt", F, normal)
        F = F - (along * self.passes[None])[..., None] * normal[:, :, None, :]  # eq. 58
        Fd = F.sum(axis=2)  # (B, N, 3)
        Md = _cross(H[:, 1:], F).sum(axis=2)  # moments about the base origin
        if gravity is not None:
            wd = self.disk_mass * gravity
            Fd = Fd + wd
            Md = Md + _cross(o[:, 1:], wd)
        if f_tip is not None:
            Fd[:, -1] += f_tip
            Md[:, -1] += _cross(o[:, -1], f_tip)
        if m_tip is not None:
            Md[:, -1] += m_tip
        # Backbone weight of subsegment j: the cut at its start carries all of it, the cut at
        # its midpoint only the distal half (at that half's centroid).
        if gravity is not None:
            ws = self.sub_mass[None, :, None] * gravity
            Fb, Mb = ws, _cross(cen, ws)
        else:
            Fb = Mb = np.zeros_like(Fd)
        S = np.cumsum((Fd + Fb)[:, ::-1], axis=1)[:, ::-1]  # force carried into subsegment j
        W = np.cumsum((Md + Mb)[:, ::-1], axis=1)[:, ::-1]
        if halves is None:
            M = W - _cross(o[:, :-1], S)  # about O_{j-1}
            m = np.einsum("bjlk,bjl->bjk", G[:, :-1], M)  # in the frame of disk j-1
        else:
            mid, Gmid, cdist = halves
            Sm, Wm = S, W
            if gravity is not None:
                Sm = S - Fb / 2
                Wm = W - Mb + _cross(cdist, Fb / 2)
            M = Wm - _cross(mid, Sm)  # about the subsegment's midpoint
            m = np.einsum("bjlk,bjl->bjk", Gmid, M)  # in the midpoint frame
            if self.moment_point == "simpson":
                # Simpson's rule over the arc: (start + 4 mid + end) / 6, each in its own
                # frame (the curvature vector has the same body-frame components all along).
                m0 = np.einsum("bjlk,bjl->bjk", G[:, :-1], W - _cross(o[:, :-1], S))
                Se, We = S - Fb, W - Mb  # the cut just before disk j: its loads, not the arc's
                m1 = np.einsum("bjlk,bjl->bjk", G[:, 1:], We - _cross(o[:, 1:], Se))
                m = (m0 + 4.0 * m + m1) / 6.0
        kv = x.reshape(x.shape[0], self.n, 2)
        res = np.empty_like(kv)
        res[..., 0] = -self.ei * kv[..., 1] - m[..., 0]
        res[..., 1] = self.ei * kv[..., 0] - m[..., 1]
        return res.reshape(x.shape[0], -1), G, o, H

    def residual(self, curvature, tensions_n, *, gravity_m_s2=None, tip_force_n=None, tip_moment_nm=None):
        """Moment residuals (2N,) [N m] of a given shape ``curvature`` (N, 2) under the loads."""
        args = self._loads(tensions_n, gravity_m_s2, tip_force_n, tip_moment_nm)
        x = np.asarray(curvature, dtype=float).reshape(1, -1)
        return self._residual(x, *args)[0][0]

    def _jacobian(self, x, args):
        """Forward-difference Jacobian of the residual, all columns in one batched pass."""
        h = 1e-7 * np.maximum(1.0, np.abs(x))
        X = np.vstack([x[None, :], x[None, :] + np.diag(h)])
        R = self._residual(X, *args)[0]
        return (R[1:] - R[0]).T / h[None, :], R[0]

    # --- input checks --------------------------------------------------------------------
    def _loads(self, tensions_n, gravity_m_s2, tip_force_n, tip_moment_nm):
        T = np.asarray(tensions_n, dtype=float)
        nt = self.robot.n_tendons
        if T.shape != (nt,):
            raise ValueError(f"expected {nt} tendon tensions, got shape {T.shape}")
        if not np.all(np.isfinite(T)):
            raise ValueError(f"tendon tensions must be finite, got {T}")
        if np.any(T < 0):
            raise ValueError(f"a tendon can only pull: tensions must be >= 0 N, got {T}")
        limit = self.robot.tendons.tendon_limit_n
        if np.any(T > limit):
            raise ValueError(f"tensions {T} N exceed the tendon limit of {limit} N")

        def vec(name, value):
            if value is None:
                return None
            v = np.asarray(value, dtype=float)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
            return v if np.any(v) else None

        g = self.robot.gravity_m_s2 if gravity_m_s2 is None else gravity_m_s2
        return T, vec("gravity_m_s2", g), vec("tip_force_n", tip_force_n), vec("tip_moment_nm", tip_moment_nm)

    # --- solving -------------------------------------------------------------------------
    def solve(
        self,
        tensions_n,
        *,
        gravity_m_s2=None,
        tip_force_n=None,
        tip_moment_nm=None,
        warm_start: "StaticsResult | np.ndarray | None" = None,
    ) -> StaticsResult:
        """Equilibrium shape under tendon tensions (n_tendons,) [N].

        gravity_m_s2: (3,) overrides the robot's gravity vector ((0, 0, 0) turns it off).
        tip_force_n, tip_moment_nm: (3,) external load at the tip, base frame.
        warm_start: a previous result or an (N, 2) curvature array to start from; the
            straight arm otherwise.
        """
        args = self._loads(tensions_n, gravity_m_s2, tip_force_n, tip_moment_nm)
        if warm_start is None:
            x = np.zeros(2 * self.n)
        else:
            k = warm_start.curvature if isinstance(warm_start, StaticsResult) else warm_start
            x = np.asarray(k, dtype=float).reshape(-1).copy()
            if x.shape != (2 * self.n,) or not np.all(np.isfinite(x)):
                raise ValueError(f"warm_start must be ({self.n}, 2) finite curvatures")
        x, iterations, (res, G, o, H) = self._newton(x, args, reuse=warm_start is not None)
        err = float(np.max(np.abs(res)))
        if not err <= self.tol_nm and self.fallback:
            x, iterations = self._levenberg_marquardt(x, args)
            res, G, o, H = self._residual(x[None, :], *args)
            err = float(np.max(np.abs(res)))
        if not err <= self.tol_nm:
            raise StaticsConvergenceError(
                f"PCC statics did not converge for tensions {args[0]} N: largest moment "
                f"residual {err:.3g} N m > tol {self.tol_nm:g} N m. The load may buckle the "
                "arm (gravity on a too-flexible upright arm) or be far outside the workspace; "
                "try a warm start from a nearby solution."
            )
        return self._result(x, args[0], G[0], o[0], H[0], err, iterations)

    def _newton(self, x, args, reuse):
        """Damped quasi-Newton iterations. Returns x, iterations, and the last evaluation.

        The inverse Jacobian starts from a finite-difference Jacobian (or, on a warm solve,
        from the previous solve's) and is kept current by Broyden's rank-one ("good")
        update; it is recomputed whenever an iteration fails to halve the residual.
        """
        ev = self._residual(x[None, :], *args)
        r = ev[0][0]
        err = np.max(np.abs(r))
        fresh = not (reuse and self._jinv is not None)
        for it in range(1, self.max_iter + 1):
            if err <= self.tol_nm:
                return x, it - 1, ev
            if fresh:
                J, r = self._jacobian(x, args)
                self._jinv = np.linalg.inv(J)
            jinv = self._jinv
            step = jinv @ r
            # Backtracking on the residual norm keeps large cold steps safe.
            alpha = 1.0
            while True:
                x_new = x - alpha * step
                ev_new = self._residual(x_new[None, :], *args)
                r_new = ev_new[0][0]
                err_new = np.max(np.abs(r_new))
                if err_new < err or alpha < 1e-3:
                    break
                alpha *= 0.5
            dx, dr = x_new - x, r_new - r
            jdr = jinv @ dr
            denom = dx @ jdr
            if abs(denom) > 1e-300:
                self._jinv = jinv + np.outer(dx - jdr, dx @ jinv) / denom  # Broyden, eq. (S-M)
            fresh = not err_new < 0.5 * err
            x, ev, r, err = x_new, ev_new, r_new, err_new
        return x, self.max_iter, ev

    def _levenberg_marquardt(self, x, args):
        sol = scipy.optimize.root(
            lambda y: self._residual(y[None, :], *args)[0][0],
            x,
            jac=lambda y: self._jacobian(y, args)[0],
            method="lm",
            options={"xtol": 1e-15, "ftol": 1e-15, "maxiter": 2000},
        )
        return sol.x, int(sol.nfev)

    def _result(self, x, T, G, o, H, err, iterations):
        pieces = np.linalg.norm(H[:-1] - H[1:], axis=-1)  # (N, T)
        lengths = (pieces * self.reaches).sum(axis=0)
        return StaticsResult(
            curvature=x.reshape(self.n, 2).copy(),
            disk_positions_m=o.copy(),
            disk_rotations=G.copy(),
            tip_m=o[-1].copy(),
            tendon_lengths_m=lengths,
            tensions_n=T.copy(),
            residual_nm=err,
            iterations=iterations,
        )


def solve_statics(robot: Robot, tensions_n, **kwargs) -> StaticsResult:
    """One-off solve: ``PCCStatics(robot).solve(tensions_n, **kwargs)``."""
    return PCCStatics(robot).solve(tensions_n, **kwargs)
