"""Constant-curvature kinematics of a multi-segment TDCR, its tendon-length Jacobian and projectors.

Configuration of segment k: ``q_k = (s_k, theta_x_k, theta_y_k)``, its arc length and its
bending vector, i.e. the bending angle theta_k = kappa_k s_k split along the bending plane
angle phi_k: ``theta_x = theta cos(phi)``, ``theta_y = theta sin(phi)``. This is the
(kappa, phi, s) of Jones and Walker (2006) in coordinates that stay smooth through the
straight configuration, where phi is undefined.

Tendon lengths (continuous tendon routing at pitch radius r_i and angle alpha_i; tendon i
runs through every segment k up to the one it ends in)::

    l_i = sum_k [ s_k - r_i (theta_x_k cos alpha_i + theta_y_k sin alpha_i) ]       (1)

which is Jones and Walker's l_i = s (1 - kappa r_i cos(alpha_i - phi)) summed over the
segments a tendon crosses. (1) is linear, ``L = M q``: ``M`` is block lower triangular and,
with three tendons per segment, square and invertible, so lengths -> configuration is the
closed form ``q = M^-1 L`` (least squares with more tendons per segment). For three tendons
at 120 deg this is exactly Jones and Walker's s = (l1 + l2 + l3) / 3, kappa, phi formulas.

Segment transform (rotation about the axis (-sin phi, cos phi, 0) by theta, Rodrigues)::

    K = [w]x,  w = (-theta_y, theta_x, 0)
    R = I + A K + B K^2,   p = s (B theta_x, B theta_y, A)
    A = sin(theta)/theta,  B = (1 - cos(theta))/theta^2

A and B are smooth functions of t = theta^2; near t = 0 their Taylor series are used, so
nothing divides by zero at the straight configuration.

Tip Jacobian (paper eq. 1): ``J = dX/dL = (dX/dq) M^+`` with dX/dq in closed form below.
"""

from __future__ import annotations

import math

import numpy as np

from ..robot import Robot

__all__ = [
    "Kinematics",
    "arc_functions",
    "segment_transform",
    "tip_pose",
    "config_jacobian",
    "right_pseudo_inverse",
    "velocity_null_space_projector",
    "force_null_space_projector",
]

# Below this theta^2 the Taylor series are used. Both branches are accurate to about
# 1e-14 relative there: the closed forms lose digits to cancellation as theta -> 0, the
# six-term series lose them to truncation as theta grows.
_SERIES_T = 0.1
_N_TERMS = 6
# A(t) = sum (-1)^n t^n / (2n+1)!, B(t) = sum (-1)^n t^n / (2n+2)!, C(t) = sum (-1)^n t^n / (2n+3)!
_A = [(-1) ** n / math.factorial(2 * n + 1) for n in range(_N_TERMS + 1)]
_B = [(-1) ** n / math.factorial(2 * n + 2) for n in range(_N_TERMS + 1)]
_C = [(-1) ** n / math.factorial(2 * n + 3) for n in range(_N_TERMS + 1)]
_DA = [(n + 1) * _A[n + 1] for n in range(_N_TERMS)]
_DB = [(n + 1) * _B[n + 1] for n in range(_N_TERMS)]
_A_REV, _B_REV, _DA_REV, _DB_REV = (tuple(reversed(c)) for c in (_A, _B, _DA, _DB))


def _series(coef, t):
    acc = 0.0 * t
    for c in reversed(coef):
        acc = acc * t + c
    return acc


def arc_functions(t: float) -> tuple[float, float, float, float]:
    """A(t), B(t) and their derivatives dA/dt, dB/dt, with t = theta^2.

    A = sin(theta)/theta, B = (1 - cos theta)/theta^2.
    """
    if t < _SERIES_T:
        a = b = da = db = 0.0
        for ca, cb in zip(_A_REV, _B_REV):
            a = a * t + ca
            b = b * t + cb
        for ca, cb in zip(_DA_REV, _DB_REV):
            da = da * t + ca
            db = db * t + cb
        return a, b, da, db
    th = math.sqrt(t)
    s, c = math.sin(th), math.cos(th)
    a = s / th
    b = (1.0 - c) / t
    da = (th * c - s) / (2.0 * t * th)
    db = (th * s - 2.0 * (1.0 - c)) / (2.0 * t * t)
    return a, b, da, db


def arc_functions_array(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vectorized A(t), B(t) and C(t) = (theta - sin theta)/theta^3, t = theta^2 (any shape).

    C gives the centroid of a circular arc: ``s (C theta_x, C theta_y, B)``.
    """
    t = np.asarray(t, dtype=float)
    small = t < _SERIES_T
    tt = np.where(small, 1.0, t)
    th = np.sqrt(tt)
    sn, cs = np.sin(th), np.cos(th)
    a = np.where(small, _series(_A, t), sn / th)
    b = np.where(small, _series(_B, t), (1.0 - cs) / tt)
    c = np.where(small, _series(_C, t), (th - sn) / (tt * th))
    return a, b, c


def segment_transform(s: float, tx: float, ty: float) -> tuple[np.ndarray, np.ndarray]:
    """Rotation (3, 3) and translation (3,) from a segment's base frame to its end frame."""
    a, b, _, _ = arc_functions(tx * tx + ty * ty)
    return np.array(_rotation(a, b, tx, ty)).reshape(3, 3), np.array([s * b * tx, s * b * ty, s * a])


def _rotation(a, b, tx, ty):
    """R = I + A K + B K^2 as a row-major 9-tuple (plain floats: this is the hot path)."""
    return (
        1.0 - b * tx * tx, -b * tx * ty, a * tx,
        -b * tx * ty, 1.0 - b * ty * ty, a * ty,
        -a * tx, -a * ty, 1.0 - b * (tx * tx + ty * ty),
    )


def _matvec(R, w):
    return (
        R[0] * w[0] + R[1] * w[1] + R[2] * w[2],
        R[3] * w[0] + R[4] * w[1] + R[5] * w[2],
        R[6] * w[0] + R[7] * w[1] + R[8] * w[2],
    )


def _matmul(R, S):
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = R
    s0, s1, s2, s3, s4, s5, s6, s7, s8 = S
    return (
        r0 * s0 + r1 * s3 + r2 * s6, r0 * s1 + r1 * s4 + r2 * s7, r0 * s2 + r1 * s5 + r2 * s8,
        r3 * s0 + r4 * s3 + r5 * s6, r3 * s1 + r4 * s4 + r5 * s7, r3 * s2 + r4 * s5 + r5 * s8,
        r6 * s0 + r7 * s3 + r8 * s6, r6 * s1 + r7 * s4 + r8 * s7, r6 * s2 + r7 * s5 + r8 * s8,
    )


def _segment_derivatives(s, tx, ty, w):
    """d(p + R w)/d(s, tx, ty) for one segment, as three 3-tuples (one per parameter).

    ``w`` is a point given in the segment's end frame (the rest of the arm's tip).
    With A' = dA/dt, B' = dB/dt: dA/dtx = 2 tx A', dB/dtx = 2 tx B' (and likewise for ty).
    """
    t = tx * tx + ty * ty
    a, b, da, db = arc_functions(t)
    wx, wy, wz = w
    ax, bx = 2.0 * tx * da, 2.0 * tx * db
    ay, by = 2.0 * ty * da, 2.0 * ty * db
    kw = (tx * wz, ty * wz, -tx * wx - ty * wy)  # K w
    dot = tx * wx + ty * wy
    k2w = (-tx * dot, -ty * dot, -t * wz)  # K^2 w
    kxw, kyw = (wz, 0.0, -wx), (0.0, wz, -wy)  # (dK/dtx) w, (dK/dty) w
    k2xw = (-(tx * wx + dot), -ty * wx, -2.0 * tx * wz)  # d(K^2)/dtx w
    k2yw = (-tx * wy, -(ty * wy + dot), -2.0 * ty * wz)  # d(K^2)/dty w
    dp_x = (s * (bx * tx + b), s * bx * ty, s * ax)
    dp_y = (s * by * tx, s * (by * ty + b), s * ay)
    d_tx = [dp_x[i] + ax * kw[i] + a * kxw[i] + bx * k2w[i] + b * k2xw[i] for i in (0, 1, 2)]
    d_ty = [dp_y[i] + ay * kw[i] + a * kyw[i] + by * k2w[i] + b * k2yw[i] for i in (0, 1, 2)]
    d_s = (b * tx, b * ty, a)
    return d_s, d_tx, d_ty


def _chain(q):
    """Segment rotations and translations (9- and 3-tuples) of configuration q (K lists of 3),
    and w_k, the tip in each segment's end frame, from the tip back."""
    K = len(q)
    Rs, ps = [], []
    for s, tx, ty in q:
        a, b, _, _ = arc_functions(tx * tx + ty * ty)
        Rs.append(_rotation(a, b, tx, ty))
        ps.append((s * b * tx, s * b * ty, s * a))
    w = [(0.0, 0.0, 0.0)] * K
    for k in range(K - 1, 0, -1):
        Rw = _matvec(Rs[k], w[k])
        w[k - 1] = (ps[k][0] + Rw[0], ps[k][1] + Rw[1], ps[k][2] + Rw[2])
    return Rs, ps, w


def _tip(Rs, ps, w) -> np.ndarray:
    """The tip (3,) from ``_chain``'s output: the first segment's end plus the rest of the arm."""
    Rw = _matvec(Rs[0], w[0])
    return np.array([ps[0][0] + Rw[0], ps[0][1] + Rw[1], ps[0][2] + Rw[2]])


def tip_pose(q) -> tuple[np.ndarray, np.ndarray]:
    """Tip position (3,) [m] and orientation (3, 3) of configuration ``q`` (K rows of s,
    theta_x, theta_y), from the one chain (``_chain``)."""
    Rs, ps, w = _chain(np.asarray(q, dtype=float).tolist())
    G = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    for R in Rs:
        G = _matmul(G, R)
    return _tip(Rs, ps, w), np.array(G).reshape(3, 3)


def config_jacobian(q, *, bending_only: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Tip position (3,) [m] and dX/dq of configuration ``q``: (3, 3 K) over (s, theta_x,
    theta_y) per segment, or with ``bending_only`` (3, 2 K) over the bending angles, arc
    lengths held. Segment by segment from the tip back: with w_k the tip in the end frame of
    segment k, ``X = o_{k-1} + G_{k-1} (p_k + R_k w_k)`` and so
    ``dX/dq_k = G_{k-1} d(p_k + R_k w_k)/dq_k``. Written with plain floats: a control loop calls
    this at every period."""
    q = np.asarray(q, dtype=float).tolist()
    Rs, ps, w = _chain(q)
    columns = []
    G = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    for k in range(len(q)):
        d_s, d_tx, d_ty = _segment_derivatives(*q[k], w[k])
        columns.extend(_matvec(G, d) for d in ((d_tx, d_ty) if bending_only else (d_s, d_tx, d_ty)))
        G = _matmul(G, Rs[k])
    return _tip(Rs, ps, w), np.array(columns).T


class Kinematics:
    """CC kinematics of ``robot``: tendon lengths <-> configuration -> disk frames, tip, Jacobian.

    Tendon lengths are measured from the base disk to each tendon's end disk [m]; with the
    arm straight, ``l_i`` is the length of the segments tendon i spans.
    """

    def __init__(self, robot: Robot):
        self.robot = robot
        K, n = robot.n_segments, robot.n_tendons
        M = np.zeros((n, 3 * K))
        seg = robot.tendon_segment
        r, alpha = robot.tendon_radii_m, robot.tendon_angles_rad
        for i in range(n):
            for k in range(seg[i] + 1):
                M[i, 3 * k : 3 * k + 3] = (1.0, -r[i] * math.cos(alpha[i]), -r[i] * math.sin(alpha[i]))
        self.length_matrix = M  # L = M q, eq. (1) of the module docstring
        self._n_shape = (n,)
        self._M_pinv = np.linalg.pinv(M)
        self._M_pinv_bending = np.delete(self._M_pinv, np.arange(0, 3 * K, 3), axis=0)  # (2 K, n)
        if np.linalg.matrix_rank(M) < 3 * K:
            raise ValueError("tendon layout does not determine the configuration (rank-deficient M)")
        straight = np.zeros((K, 3))
        straight[:, 0] = [s.length_m for s in robot.segments]
        self.straight_lengths_m = self.lengths_from_config(straight)

    # --- joint space <-> configuration ---------------------------------------------------
    def lengths_from_config(self, q) -> np.ndarray:
        """(K, 3) configuration [m, rad, rad] -> (n_tendons,) tendon lengths [m]."""
        return self.length_matrix @ np.asarray(q, dtype=float).reshape(-1)

    def config_from_lengths(self, lengths_m) -> np.ndarray:
        """(n_tendons,) tendon lengths [m] -> (K, 3) configuration (s, theta_x, theta_y).

        Raises ValueError for a wrong shape, a non-finite length, or lengths that give a
        segment a non-positive arc length.
        """
        L = np.asarray(lengths_m, dtype=float)
        if L.shape != self._n_shape:
            raise ValueError(f"expected {self._n_shape[0]} tendon lengths, got shape {L.shape}")
        q = (self._M_pinv @ L).reshape(-1, 3)
        arcs = q[:, 0].tolist()
        if not all(a > 0.0 for a in arcs):  # also false for NaN
            raise ValueError(f"tendon lengths {L} give segment arc lengths {arcs}: must be finite and > 0")
        return q

    # --- forward kinematics --------------------------------------------------------------
    def tip(self, lengths_m) -> np.ndarray:
        """(n_tendons,) tendon lengths [m] -> (3,) tip position in the base frame [m]."""
        return tip_pose(self.config_from_lengths(lengths_m))[0]

    def tip_and_jacobian(self, lengths_m) -> tuple[np.ndarray, np.ndarray]:
        """Tip position (3,) [m] and linear Jacobian J = dX/dL (3, n_tendons) [m/m] (eq. 1):
        ``J = dX/dq M^+`` (``config_jacobian``)."""
        tip, dX_dq = config_jacobian(self.config_from_lengths(lengths_m))
        return tip, dX_dq @ self._M_pinv

    def jacobian(self, lengths_m) -> np.ndarray:
        """(n_tendons,) tendon lengths [m] -> (3, n_tendons) Jacobian dX/dL (eq. 1)."""
        return self.tip_and_jacobian(lengths_m)[1]

    def bending_config_jacobian(self, lengths_m) -> np.ndarray:
        """(3, 2 K) d tip / d(theta_x_1, theta_y_1, ..., theta_x_K, theta_y_K), arc lengths held:
        the tip's motion per bending angle of each segment [m/rad] (the bending columns of dX/dq)."""
        return config_jacobian(self.config_from_lengths(lengths_m), bending_only=True)[1]

    def bending_jacobian(self, lengths_m, config_jacobian: np.ndarray | None = None) -> np.ndarray:
        """(3, n_tendons) dX/dL through the bending of the segments only, arc lengths held.

        On an arm whose backbone does not stretch, the common-mode part of a segment's
        tendon lengths does not move the tip; this Jacobian leaves it out (its rows are
        orthogonal to equal length changes of one segment's tendons, for three or more
        tendons evenly spread). ``config_jacobian``: ``bending_config_jacobian(lengths_m)``
        when the caller has it already.
        """
        Jt = self.bending_config_jacobian(lengths_m) if config_jacobian is None else config_jacobian
        # the bending rows of M^+ (those of theta_x, theta_y; the arc lengths' rows drop out)
        return Jt @ self._M_pinv_bending

    def disk_frames(self, lengths_m) -> tuple[np.ndarray, np.ndarray]:
        """Positions (n_disks + 1, 3) [m] and rotations (n_disks + 1, 3, 3) of every disk.

        Base disk first. Each segment is one circular arc; its disks sit at equal arc steps.
        """
        q = self.config_from_lengths(lengths_m)
        pos = [np.zeros(3)]
        rot = [np.eye(3)]
        G, o = np.eye(3), np.zeros(3)
        for (s, tx, ty), seg in zip(q, self.robot.segments):
            for j in range(1, seg.n_disks + 1):
                f = j / seg.n_disks
                R, p = segment_transform(f * s, f * tx, f * ty)
                pos.append(o + G @ p)
                rot.append(G @ R)
            R, p = segment_transform(s, tx, ty)
            o = o + G @ p
            G = G @ R
        return np.array(pos), np.array(rot)


# --- arc parameters -------------------------------------------------------------------------
def arc_parameters(q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(K, 3) configuration -> curvature kappa [1/m], bending-plane angle phi [rad], arc length s [m].

    phi is set to 0 where the segment is straight (it is undefined there).
    """
    q = np.asarray(q, dtype=float).reshape(-1, 3)
    s, tx, ty = q[:, 0], q[:, 1], q[:, 2]
    theta = np.hypot(tx, ty)
    return theta / s, np.arctan2(ty, tx), s


def config_from_arc(kappa, phi, s) -> np.ndarray:
    """Curvature [1/m], bending-plane angle [rad], arc length [m] per segment -> (K, 3) configuration."""
    kappa, phi, s = (np.atleast_1d(np.asarray(x, dtype=float)) for x in (kappa, phi, s))
    theta = kappa * s
    return np.stack([s, theta * np.cos(phi), theta * np.sin(phi)], axis=1)


Kinematics.arc_parameters = staticmethod(arc_parameters)
Kinematics.config_from_arc = staticmethod(config_from_arc)


# --- pseudo-inverse and null-space projectors (paper section 2.2) ---------------------------
def right_pseudo_inverse(J: np.ndarray) -> np.ndarray:
    """J^+ = J^T (J J^T)^-1 (eq. 2): (m, n) full row rank -> (n, m), with J J^+ = I (eq. 3)."""
    J = np.asarray(J, dtype=float)
    return J.T @ np.linalg.solve(J @ J.T, np.eye(J.shape[0]))


def velocity_null_space_projector(J: np.ndarray) -> np.ndarray:
    """I - J^+ J (eq. 4): tendon-rate vectors it maps give no tip velocity, J (I - J^+ J) = 0."""
    J = np.asarray(J, dtype=float)
    return np.eye(J.shape[1]) - right_pseudo_inverse(J) @ J


def force_null_space_projector(J: np.ndarray) -> np.ndarray:
    """I - (J^-T)^+ J^-T with J^-T = (J^T)^+ (eq. 5): tensions it maps give no task-space force.

    Algebraically (J^-T)^+ = J^T, so this equals the projector of eq. 4; it is computed here
    the way eq. 5 reads, and the tests check the identity.
    """
    J = np.asarray(J, dtype=float)
    J_mT = np.linalg.pinv(J.T)  # (m, n): F = J^-T T
    return np.eye(J.shape[1]) - np.linalg.pinv(J_mT) @ J_mT
