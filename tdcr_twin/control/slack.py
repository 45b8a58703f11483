"""Tendon-slack handling (paper section 2.2): from the raw transpose-Jacobian tensions, which
may be negative (a tendon cannot push), to tensions in [floor, working limit].

Strategies (the paper compares the first three; "segment" is its choice and the default):

- "uniform": add one fixed pretension to every tendon, found offline as the magnitude of the
  worst negative tension along the path (``uniform_pretension_n``);
- "segment": add the magnitude of a segment's most negative tension to all tendons of that
  segment. Equal tension in the tendons of a segment makes no net moment in its disks, so the
  tip stays (nearly) where it is;
- "all": add the magnitude of the most negative tension to all tendons;
- "nullspace": eq. 5, T+ = T + [I - (J^-T)^+ J^-T] zeta: lift along the null-space image of
  a uniform pretension, w = N 1, by the smallest multiple that clears the floor (falls back
  to "segment" when w does not lift every slack tendon).

All of them then add the floor and clip to the working limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..pcc.kinematics import force_null_space_projector

__all__ = ["SLACK_STRATEGIES", "SlackHandler"]

SLACK_STRATEGIES = ("segment", "all", "uniform", "nullspace")


@dataclass
class SlackHandler:
    """tendon_segment: (n,) segment index of each tendon; floor_n and limit_n [N]."""

    tendon_segment: np.ndarray
    floor_n: float
    limit_n: float
    strategy: str = "segment"
    uniform_pretension_n: float = 0.0

    def __post_init__(self):
        self.tendon_segment = np.asarray(self.tendon_segment, dtype=int)
        if self.strategy not in SLACK_STRATEGIES:
            raise ValueError(f"slack strategy must be one of {SLACK_STRATEGIES}, got {self.strategy!r}")
        if not (0 <= self.floor_n < self.limit_n and np.isfinite(self.limit_n)):
            raise ValueError(f"need 0 <= floor_n < limit_n, got floor {self.floor_n}, limit {self.limit_n}")
        if not self.uniform_pretension_n >= 0:
            raise ValueError(f"uniform_pretension_n must be >= 0, got {self.uniform_pretension_n}")
        self._segments = [np.flatnonzero(self.tendon_segment == k) for k in np.unique(self.tendon_segment)]
        # Tendons numbered segment by segment, the same count in each: a reshape does it.
        sizes = {len(idx) for idx in self._segments}
        order = np.concatenate(self._segments)
        self._grid = (len(self._segments), sizes.pop()) if len(sizes) == 1 and np.array_equal(
            order, np.arange(order.size)) else None

    def apply(self, raw_n: np.ndarray, jacobian: np.ndarray | None = None) -> np.ndarray:
        """(n,) raw tensions [N] -> (n,) tensions in [floor, limit] [N]."""
        T = np.array(raw_n, dtype=float)
        if not np.isfinite(T.sum()):
            raise ValueError(f"raw tensions must be finite, got {T}")
        if self.strategy == "segment":
            T = self._per_segment(T)
        elif self.strategy == "all":
            T = T + max(0.0, -T.min())
        elif self.strategy == "uniform":
            T = T + self.uniform_pretension_n
        else:
            if jacobian is None:
                raise ValueError("the nullspace strategy needs the Jacobian")
            w = force_null_space_projector(jacobian) @ np.ones(T.size)
            slack = T < 0
            if np.any(slack) and np.all(w[slack] > 1e-9):
                T = T + np.max(-T[slack] / w[slack]) * w
            else:
                T = self._per_segment(T)
        return np.minimum(np.maximum(T + self.floor_n, self.floor_n), self.limit_n)

    def without_common_mode(self, T_n) -> np.ndarray:
        """(n,) tensions [N] less each segment's smallest: the lowest tendon of every segment
        at 0 (equal tension in a segment's tendons makes no net moment on its disks)."""
        T = np.array(T_n, dtype=float)
        for idx in self._segments:
            T[idx] -= T[idx].min()
        return T

    def _per_segment(self, T):
        if self._grid is not None:
            Tm = T.reshape(self._grid)
            Tm -= np.minimum(Tm.min(axis=1), 0.0)[:, None]
            return T
        for idx in self._segments:
            low = T[idx].min()
            if low < 0.0:
                T[idx] -= low
        return T
