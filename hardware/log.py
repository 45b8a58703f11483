"""Per-cycle log of a hardware run: one CSV row per inner cycle, flushed as it is written so
that a crash or a trip loses nothing; the one definition of its columns (``COLUMNS``, by
quantity in ``GROUPS``) and their readers (``read_columns``, ``load_log``, ``stacked``,
``camera_samples``), which the sim-to-real tools use, and ``tracking_result`` for the tables and
plots of the paper's Figure 13 (``tdcr_twin.tasks.evaluation.TrackingResult``).

Columns (``COLUMNS``, in order): wall_s (monotonic wall clock), t_s (board clock from the
run's start), phase (pretension, preroll, track, harmonic, steps), cycle, the reference and
the camera tip (``GROUPS`` "ref", "tip"), tip_valid, reprojection_px, tip_age_s (how old the
camera frames were at the cycle, in robot seconds: wall age / time scale), then the groups
gains, desired, tensions, goals, positions and lengths (names and units at ``GROUPS``),
sequence (load-cell sample), overrun (the cycle started late), flags ('|'-separated).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

__all__ = ["COLUMNS", "GROUPS", "TEXT", "CycleLog", "camera_samples", "group", "load_log", "missing", "named",
           "read_columns", "stacked", "tracking_result"]

# the per-channel quantities, by group: name pattern and channel labels
GROUPS = {
    "ref": ("ref_{}_m", "xyz"), "tip": ("tip_{}_m", "xyz"),   # reference and camera tip [m]
    "gains": ("k{}", range(1, 10)),                            # eq. 14 order
    "desired": ("Td{}_n", range(1, 7)), "tensions": ("T{}_n", range(1, 7)),  # [N]
    "goals": ("goal{}", range(1, 7)), "positions": ("pos{}", range(1, 7)),   # [ticks]
    "lengths": ("L{}_m", range(1, 7)),                         # servo-derived tendon lengths [m]
}


def group(kind: str, n: int | None = None) -> list[str]:
    """The column names of one quantity (a key of ``GROUPS``); ``n``: the first n channels
    (a robot with fewer tendons)."""
    if kind not in GROUPS:
        raise ValueError(f"no column group {kind!r}; choose from {sorted(GROUPS)}")
    pattern, labels = GROUPS[kind]
    return [pattern.format(c) for c in list(labels)[:n]]


COLUMNS = (["wall_s", "t_s", "phase", "cycle", *group("ref"), *group("tip"), "tip_valid", "reprojection_px",
            "tip_age_s", *group("gains"), *group("desired"), *group("tensions"), *group("goals"),
            *group("positions"), *group("lengths"), "sequence", "overrun", "flags"])
TEXT = {"phase", "flags"}


def named(kind: str, values, cast=float) -> dict:
    """One quantity's values by column name, for ``CycleLog.write``: the first ``len(values)``
    channels of the group, each value ``cast``."""
    values = list(values)
    return {c: cast(v) for c, v in zip(group(kind, len(values)), values, strict=True)}


def stacked(cols: dict, kind: str, n: int | None = None) -> np.ndarray:
    """The columns of one quantity side by side: (rows, channels)."""
    return np.column_stack([cols[c] for c in group(kind, n)])


def missing(cols: dict, names) -> list[str]:
    """The names among ``names`` that ``cols`` lacks."""
    return [c for c in names if c not in cols]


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


def read_columns(path: str | Path, *, text=TEXT) -> dict:
    """A CSV with a header as columns: the ``text`` columns as lists of strings, the others
    as floats (empty cells NaN) where every value parses, else as strings. Any CSV of this
    shape, not only a complete log (``load_log`` checks that)."""
    path = Path(path)
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise ValueError(f"{path}: empty file")
    header, body = rows[0], rows[1:]
    cols = {}
    for j, name in enumerate(header):
        values = [r[j] if j < len(r) else "" for r in body]
        if name in text:
            cols[name] = values
            continue
        try:
            cols[name] = np.array([float(v) if v != "" else np.nan for v in values])
        except ValueError:
            cols[name] = values
    return cols


def camera_samples(cols: dict, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rows among ``keep`` where the camera gave a new valid tip, and the time [s] each
    sample's frames were taken (``t_s`` minus ``tip_age_s`` when logged), strictly
    increasing: (row indices, times)."""
    tip = stacked(cols, "tip")
    ok = keep & np.all(np.isfinite(tip), axis=1)
    if "tip_valid" in cols:
        ok &= cols["tip_valid"] == 1
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        return idx, np.zeros(0)
    new = np.concatenate([[True], np.any(np.diff(tip[idx], axis=0) != 0, axis=1)])  # a new camera sample
    idx = idx[new]
    t = cols["t_s"][idx]
    if "tip_age_s" in cols and np.all(np.isfinite(cols["tip_age_s"][idx])):
        # the camera saw the tip when its frames were taken, not when the cycle read them
        t = t - cols["tip_age_s"][idx]
    order = np.argsort(t, kind="stable")
    idx, t = idx[order], t[order]
    rising = np.concatenate([[True], np.diff(t) > 0])
    return idx[rising], t[rising]


def load_log(path: str | Path) -> dict:
    """The log as columns: text columns as lists of str, the rest as float arrays (empty
    cells NaN). A file that is not such a log raises ValueError naming the file."""
    path = Path(path)
    cols = read_columns(path)
    lacking = missing(cols, COLUMNS)
    if lacking:
        raise ValueError(f"{path}: not a hardware log (missing columns {lacking[:5]}...)")
    bad = [c for c in COLUMNS if c not in TEXT and isinstance(cols[c], list)]
    if bad:
        raise ValueError(f"{path}: column {bad[0]} holds values that are not numbers")
    return cols


def tracking_result(log: dict, *, floor_n: float, limit_n: float, preroll_converged: bool = True):
    """The track phase's rows with a valid camera tip as a ``TrackingResult`` (time from the
    phase's start, reference, camera tip, measured tensions, gains), metrics computed."""
    from tdcr_twin.tasks.evaluation import TrackingResult

    phase = np.array(log["phase"])
    keep = (phase == "track") & (log["tip_valid"] == 1)
    if not np.any(keep):
        raise ValueError("the log has no track-phase cycle with a valid camera tip")
    t = log["t_s"][keep]
    pre = log["t_s"][phase == "preroll"]
    ref, tip = stacked(log, "ref")[keep], stacked(log, "tip")[keep]
    T, G = stacked(log, "tensions")[keep], stacked(log, "gains")[keep]
    res = TrackingResult(t - t[0], ref, tip, T, G, float(pre[-1] - pre[0]) if pre.size else 0.0, preroll_converged)
    res.compute_metrics(floor_n, limit_n)
    return res
