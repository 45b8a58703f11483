"""The safety layer of the hardware loop: what may be commanded, and when to stop.

- Desired tensions are clamped to [min_pretension, soft_limit] (a slack tendon can jump off
  its pulley; the soft limit stays below the trip limit so that the controller's own
  commands never trip the rig); a non-finite desired tension trips.
- A measured tension above the trip limit or below ``-negative_tension_n`` (a wrong-sign
  calibration, a broken cell: the tension loop would wind its servo to the end), a
  load-cell sample flagged stale, saturated or over-limit, a load-cell sequence number that
  stops advancing, a tendon whose tension loop sits at its angle limit far from its target
  for longer than ``stuck_s``, a camera tip that stays invalid longer than ``tip_lost_s``,
  too many consecutive bus failures, or a board clock that jumps, trip. The board's
  watchdog bit (the host read late) is only flagged.
- A trip raises ``Trip`` with its reason; the run loop's ``finally`` turns the torque off on
  every servo and closes the port. Every trip is kept in ``trips`` with its time.
"""

from __future__ import annotations

import numpy as np

from tdcr_twin.rig.config import SafetyLimits

__all__ = ["SafetyMonitor", "Trip"]


class Trip(RuntimeError):
    """A safety trip: the loop must stop and turn the torque off."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


class SafetyMonitor:
    def __init__(self, limits: SafetyLimits, n_tendons: int = 6):
        if not isinstance(limits, SafetyLimits):
            raise TypeError("SafetyMonitor needs SafetyLimits")
        self.limits = limits
        self.n = n_tendons
        self.trips: list[tuple[float, str]] = []
        self._last_sequence: int | None = None
        self._same_sequence = 0
        self._tip_invalid_since: float | None = None
        self._stuck_since: dict[int, float] = {}
        self.flags: set[str] = set()

    def trip(self, t_s: float, reason: str) -> Trip:
        """Record a trip and return the exception to raise."""
        self.trips.append((float(t_s), reason))
        return Trip(reason)

    def desired(self, tensions_n, t_s: float) -> np.ndarray:
        """Clamp desired tensions (n,) [N] to [min_pretension, soft_limit]; flags 'clamped'."""
        T = np.asarray(tensions_n, dtype=float)
        if T.shape != (self.n,) or not np.all(np.isfinite(T)):
            raise self.trip(t_s, f"desired tensions are not {self.n} finite numbers: {T}")
        lo, hi = self.limits.min_pretension_n, self.limits.soft_limit_n
        out = np.clip(T, lo, hi)
        if np.any(T > hi):
            self.flags.add("clamped")
        return out

    def check_loadcells(self, sample, t_s: float) -> None:
        """A load-cell sample (``hardware.bus.loadcells.LoadCellSample``): trip on a tension over
        the trip limit, a stale or saturated flag, or a sequence stalled for too long."""
        T = np.asarray(sample.tensions_n, dtype=float)
        if not np.all(np.isfinite(T)):
            raise self.trip(t_s, f"load cells read non-finite tensions {T}")
        over = np.flatnonzero(T > self.limits.trip_limit_n)
        if over.size:
            i = int(over[0])
            raise self.trip(t_s, f"tendon {i + 1} at {T[i]:.1f} N, above the trip limit "
                                 f"{self.limits.trip_limit_n:g} N")
        under = np.flatnonzero(T < -self.limits.negative_tension_n)
        if under.size:
            i = int(under[0])
            raise self.trip(t_s, f"load cell {i + 1} reads {T[i]:.1f} N: a tendon cannot push (check the "
                                 "cell's wiring and calibration)")
        if sample.stale:
            raise self.trip(t_s, "the load-cell board flags its sample stale")
        if sample.over_limit:
            cells = np.flatnonzero(sample.over_limit_cells) + 1
            raise self.trip(t_s, f"the load-cell board flags cell(s) {cells.tolist()} over its limit")
        if sample.watchdog:
            self.flags.add("board_watchdog")
        if sample.saturated:
            cells = np.flatnonzero(sample.saturated_cells) + 1
            raise self.trip(t_s, f"load cell(s) {cells.tolist()} saturated")
        if self._last_sequence is not None and sample.sequence == self._last_sequence:
            self._same_sequence += 1
            if self._same_sequence >= self.limits.loadcell_stall_cycles:
                raise self.trip(t_s, f"load-cell sequence number stuck at {sample.sequence} for "
                                     f"{self._same_sequence} cycles")
        else:
            self._same_sequence = 0
        self._last_sequence = sample.sequence

    def check_tension_loop(self, at_limit, error_n, t_s: float) -> None:
        """Trip when a tendon's tension loop has held its winding angle at a limit with more
        than 1 N of error for longer than ``stuck_s`` (the servo cannot give that tension)."""
        stuck = np.asarray(at_limit, bool) & (np.abs(np.asarray(error_n, float)) > 1.0)
        for i in np.flatnonzero(~stuck):
            self._stuck_since.pop(int(i), None)
        for i in np.flatnonzero(stuck):
            since = self._stuck_since.setdefault(int(i), t_s)
            if t_s - since > self.limits.stuck_s:
                raise self.trip(t_s, f"tendon {i + 1}: its servo has been at its angle limit for "
                                     f"{t_s - since:.2f} s, {error_n[i]:+.1f} N from the desired tension")

    def check_tip(self, valid: bool, reason: str, t_s: float) -> None:
        """Trip when the camera tip has been invalid for longer than ``tip_lost_s``."""
        if valid:
            self._tip_invalid_since = None
            return
        self.flags.add("tip_invalid")
        if self._tip_invalid_since is None:
            self._tip_invalid_since = t_s
        elif t_s - self._tip_invalid_since > self.limits.tip_lost_s:
            raise self.trip(t_s, f"camera tip invalid for {t_s - self._tip_invalid_since:.2f} s "
                                 f"(last reason: {reason or 'unknown'})")
