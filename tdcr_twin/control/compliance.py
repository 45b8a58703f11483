"""The arm's task-space compliance in the constant-curvature model: how far the tip moves
per unit of task-space force that the transpose-Jacobian law applies.

With bending vectors theta = (theta_x_1, theta_y_1, ..., theta_x_K, theta_y_K) and an elastic
backbone of bending stiffness E I, segment k stores E I |theta_k|^2 / (2 s_k). The tendons'
generalized force on theta is -M_b^T T (virtual work T . dL, L = M q, M_b its bending
columns), so a tension change dT bends the arm by ``dtheta = -C_b M_b^T dT`` with
``C_b = diag(s_k / E I)`` (each segment's two bending angles). The transpose-Jacobian law
applies ``dT = -J^T dF`` with ``J = (dX/dtheta) M_b^+``; since ``M_b^T M_b^{+T} = I`` on the
bending space, the tip moves by::

    dX = Lambda dF,   Lambda = J_theta C_b J_theta^T          (3 x 3, symmetric, [m/N])

``J_theta = dX/dtheta`` (``Kinematics.bending_config_jacobian``). Lambda is the loop's plant
gain. It changes by orders of magnitude over the workspace (measured on the PCC statics by
finite differences, ``docs/workspace_control.md``): its largest eigenvalue drops about ten
times from the straight arm to a deep curl, and its smallest is 100-1000 times below the
largest (moving the tip along the arm needs an S-shape), exactly 0 on the straight arm (the
tip cannot move along the axis to first order). Gravity and the tendons' own moments are
left out: on the PCC statics the compliant eigenvalues come out 20-30 % larger on the
``default`` arm and up to 60 % larger on the upright ``long`` arm near straight (its weight
makes it softer), the stiff ones within a few per cent. The law that uses Lambda only needs
its shape and scale across the workspace, not its exact value: the gains absorb a constant
factor.
"""

from __future__ import annotations

import numpy as np

from ..pcc.kinematics import Kinematics
from ..robot import Robot

__all__ = ["TaskCompliance"]


class TaskCompliance:
    """Lambda(L) of the module docstring for ``robot`` (its backbone and segment lengths)."""

    def __init__(self, robot: Robot, kinematics: Kinematics | None = None):
        self.kinematics = Kinematics(robot) if kinematics is None else kinematics
        ei = robot.backbone.bending_stiffness_nm2
        self.bending_compliance = np.repeat([seg.length_m / ei for seg in robot.segments], 2)  # C_b [rad/(N m)]
        K = robot.n_segments
        self._M_b = np.delete(self.kinematics.length_matrix, np.arange(0, 3 * K, 3), axis=1)  # (n, 2 K)
        self._last = (None, None)  # (lengths, J_theta): a control step asks for both maps at one state

    def config_jacobian(self, lengths_m) -> np.ndarray:
        """``Kinematics.bending_config_jacobian`` at ``lengths_m``, kept for the last lengths asked
        (a control step needs it for the Jacobian, Lambda and the tension map)."""
        L = np.asarray(lengths_m, dtype=float)
        key, Jt = self._last
        if key is None or not np.array_equal(key, L):
            Jt = self.kinematics.bending_config_jacobian(L)
            self._last = (L.copy(), Jt)
        return Jt

    def tension_map(self, lengths_m) -> np.ndarray:
        """(n_tendons,) tendon lengths [m] -> (3, n_tendons) A = J_theta C_b M_b^T [m/N]: a
        tension change dT moves the tip by -A dT. Its null space holds each segment's common
        mode and, with more bending angles than tip coordinates, the shapes that bend the
        segments against each other without moving the tip."""
        Jt = self.config_jacobian(lengths_m)
        return (Jt * self.bending_compliance) @ self._M_b.T

    def null_space_part(self, lengths_m, tensions_n, rcond: float = 1e-9) -> np.ndarray:
        """The part (n_tendons,) [N] of ``tensions_n`` in the null space of ``tension_map``:
        tensions that do not move the tip (the orthogonal projection onto A's row space
        removed). A can lose rank: on the straight arm its axial row is zero, and a
        one-segment arm has two bending angles for three tip coordinates; directions whose
        singular value is below ``rcond`` times the largest count as null."""
        A = self.tension_map(lengths_m)
        T = np.asarray(tensions_n, dtype=float)
        _, sv, Vt = np.linalg.svd(A, full_matrices=False)
        rows = Vt[sv > rcond * sv[0]] if sv[0] > 0 else Vt[:0]
        return T - rows.T @ (rows @ T)

    def matrix(self, lengths_m) -> np.ndarray:
        """(n_tendons,) tendon lengths [m] -> (3, 3) Lambda [m/N]."""
        Jt = self.config_jacobian(lengths_m)
        return (Jt * self.bending_compliance) @ Jt.T

    def normalizers(self, lengths_m, floor: float) -> tuple[float, np.ndarray]:
        """The largest eigenvalue of Lambda [m/N] and the regularized inverse [N/m]::

            Lambda = V diag(lambda) V^T,  N = V diag(1 / max(lambda_i, floor * lambda_max)) V^T

        ``floor`` (0, 1] caps the gain given to the stiff directions at 1 / floor times that of
        the most compliant one (on the straight arm the axial direction has lambda = 0)."""
        if not 0 < floor <= 1:
            raise ValueError(f"floor must be in (0, 1], got {floor!r}")
        w, V = np.linalg.eigh(self.matrix(lengths_m))
        lam_max = float(w[-1])
        if not lam_max > 0:
            raise ValueError(f"task compliance has no positive eigenvalue at lengths {lengths_m}")
        return lam_max, (V / np.maximum(w, floor * lam_max)) @ V.T
