"""Per-cycle log of a hardware run: one CSV row per inner cycle, flushed as it is written so
that a crash or a trip loses nothing, and a loader that gives the twin-side tools what they
use (``tdcr_twin.evaluation.TrackingResult`` for the tables and plots of the paper's Figure 13).

Columns: wall_s (monotonic wall clock), t_s (board clock from the run's start), phase
(pretension, preroll, track, harmonic), cycle, ref_{x,y,z}_m, tip_{x,y,z}_m (camera),
tip_valid, reprojection_px, tip_age_s (how old the camera frames were at the cycle, in robot
seconds: wall age / time scale), k1..k9 (eq. 14 order), Td1..Td6_n (desired), T1..T6_n (measured), goal1..6
and pos1..6 [ticks], L1..L6_m (servo-derived lengths), sequence (load-cell sample),
overrun (the cycle started late), flags ('|'-separated).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

__all__ = ["COLUMNS", "CycleLog", "load_log", "tracking_result"]

COLUMNS = (["wall_s", "t_s", "phase", "cycle", "ref_x_m", "ref_y_m", "ref_z_m", "tip_x_m", "tip_y_m", "tip_z_m",
            "tip_valid", "reprojection_px", "tip_age_s"] + [f"k{i}" for i in range(1, 10)]
           + [f"Td{i}_n" for i in range(1, 7)] + [f"T{i}_n" for i in range(1, 7)]
           + [f"goal{i}" for i in range(1, 7)] + [f"pos{i}" for i in range(1, 7)]
           + [f"L{i}_m" for i in range(1, 7)] + ["sequence", "overrun", "flags"])
TEXT = {"phase", "flags"}


class CycleLog:
    """Append rows to ``path`` (CSV with the header above), flushing every row."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "w", newline="", encoding="utf-8")
        self._w = csv.writer(self._f)
        self._w.writerow(COLUMNS)
        self._f.flush()

    def write(self, **values) -> None:
        row = []
        for c in COLUMNS:
            v = values.get(c, "")
            row.append(v if isinstance(v, str) else (f"{v:.6g}" if isinstance(v, float) else v))
        self._w.writerow(row)
        self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()


def load_log(path: str | Path) -> dict:
    """The log as columns: text columns as lists of str, the rest as float arrays (empty
    cells NaN). A file that is not such a log raises ValueError naming the file."""
    from tdcr_twin.kinematics_validation import read_columns

    path = Path(path)
    cols = read_columns(path, text=TEXT)
    missing = [c for c in COLUMNS if c not in cols]
    if missing:
        raise ValueError(f"{path}: not a hardware log (missing columns {missing[:5]}...)")
    bad = [c for c in COLUMNS if c not in TEXT and isinstance(cols[c], list)]
    if bad:
        raise ValueError(f"{path}: column {bad[0]} holds values that are not numbers")
    return cols


def tracking_result(log: dict, *, floor_n: float, limit_n: float, preroll_converged: bool = True):
    """The track phase's rows with a valid camera tip as a ``TrackingResult`` (time from the
    phase's start, reference, camera tip, measured tensions, gains), metrics computed."""
    from tdcr_twin.evaluation import TrackingResult

    phase = np.array(log["phase"])
    keep = (phase == "track") & (log["tip_valid"] == 1)
    if not np.any(keep):
        raise ValueError("the log has no track-phase cycle with a valid camera tip")
    t = log["t_s"][keep]
    pre = log["t_s"][phase == "preroll"]
    ref = np.column_stack([log[f"ref_{a}_m"][keep] for a in "xyz"])
    tip = np.column_stack([log[f"tip_{a}_m"][keep] for a in "xyz"])
    T = np.column_stack([log[f"T{i}_n"][keep] for i in range(1, 7)])
    G = np.column_stack([log[f"k{i}"][keep] for i in range(1, 10)])
    res = TrackingResult(t - t[0], ref, tip, T, G, float(pre[-1] - pre[0]) if pre.size else 0.0, preroll_converged)
    res.compute_metrics(floor_n, limit_n)
    return res
