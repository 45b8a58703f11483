"""Measured recordings of real position-driven TDCRs (the FTDCR v4 / v6 sysid CSV files).

File format (``../shared/data/opencr-ftdcr/README.md``): a header row ``timestamp,
pattern_label, servo_<id>_mm x 9, tip_x, tip_y, tip_z``, then one quasi-static pose per
row. ``servo_<id>_mm`` is the displacement commanded to that servo [mm], positive pulls
(shortens the tendon); ``tip_*`` is the motion-capture marker [mm].

    rec = load_recording(".../tdcr_sysid_20260511-183002_val.csv")
    rec.displacements_m   # (n, 9) [m], tendon order: segment 1's three tendons first
    rec.tip_m             # (n, 3) [m]

Servos are put into tendon order with the servo-per-segment table of the README
(``SERVO_ORDER``); the robot is recognised from the servo ids in the header. The loader
refuses a malformed file with the file name and the 1-based row number of the file (the
header is row 1).

Scoring (the publishers' score): ``tip_rmse`` gives the RMSE of the tip error, raw and after
removing the mean offset between model and measurement.
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["MeasuredDataError", "Recording", "SERVO_ORDER", "load_recording", "recording_files", "tip_rmse",
           "TipScore"]

# Servo id driving each tendon, in tendon order (segment 1 base to tip, then segment 2, 3):
# the "servos per segment" row of the data README, confirmed by the tendon-pull labels
# (tendon{k}_id{servo}).
SERVO_ORDER: dict[str, tuple[int, ...]] = {
    "ftdcr_v4": (4, 3, 9, 5, 2, 8, 6, 1, 7),
    "ftdcr_v6": (1, 20, 23, 9, 6, 11, 24, 2, 3),
}

_TIP_COLUMNS = ("tip_x", "tip_y", "tip_z")


class MeasuredDataError(ValueError):
    """A recording file is malformed; the message names the file and the row."""


@dataclass(frozen=True)
class Recording:
    """One recording file.

    robot: key of ``SERVO_ORDER`` ('ftdcr_v4' or 'ftdcr_v6').
    timestamps_s: (n,) Unix time of each pose [s].
    labels: (n,) what the robot was doing (``rep1_all3_spiral_dir300``).
    displacements_m: (n, n_tendons) commanded tendon displacement, tendon order, + pulls [m].
    tip_m: (n, 3) measured marker position [m].
    servo_ids: (n_tendons,) the servo driving each tendon.
    """

    path: Path
    robot: str
    timestamps_s: np.ndarray
    labels: tuple[str, ...]
    displacements_m: np.ndarray
    tip_m: np.ndarray
    servo_ids: tuple[int, ...]

    def __len__(self) -> int:
        return len(self.labels)

    def subset(self, index) -> "Recording":
        """The rows ``index`` (a slice, an index array or a boolean mask), in that order."""
        idx = np.arange(len(self))[index]
        return Recording(self.path, self.robot, self.timestamps_s[idx], tuple(self.labels[i] for i in idx),
                         self.displacements_m[idx], self.tip_m[idx], self.servo_ids)


def _servo_columns(header: list[str], path: Path) -> tuple[str, dict[int, int]]:
    """Robot name and {servo id: column index} from the header."""
    cols = {}
    for j, name in enumerate(header):
        m = re.fullmatch(r"servo_(\d+)_mm", name.strip())
        if m:
            cols[int(m.group(1))] = j
    for robot, order in SERVO_ORDER.items():
        if set(order) == set(cols):
            return robot, cols
    known = {r: sorted(o) for r, o in SERVO_ORDER.items()}
    raise MeasuredDataError(f"{path}: row 1 (header): servo columns {sorted(cols)} match no known robot "
                            f"(servo ids per robot: {known})")


def _number(path: Path, header: list[str], row: list[str], row_no: int, j: int) -> float:
    """Column j of a row as a finite float, or MeasuredDataError naming file, row and column."""
    try:
        v = float(row[j])
    except ValueError:
        raise MeasuredDataError(f"{path}: row {row_no}, column '{header[j]}': {row[j]!r} is not a number") from None
    if not math.isfinite(v):
        raise MeasuredDataError(f"{path}: row {row_no}, column '{header[j]}': {row[j]!r} is not finite")
    return v


def load_recording(path: str | Path) -> Recording:
    """Read one sysid CSV file; mm -> m, servos -> tendon order.

    Raises MeasuredDataError naming the file and row for: a missing header column, a row
    with the wrong number of columns, a non-numeric or non-finite number, an empty file.
    """
    path = Path(path)
    try:
        f = open(path, newline="", encoding="utf-8")
    except OSError as exc:
        raise MeasuredDataError(f"cannot read recording {path}: {exc.strerror}") from exc
    with f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None:
            raise MeasuredDataError(f"{path}: the file is empty (no header row)")
        header = [h.strip() for h in header]
        required = ("timestamp", "pattern_label") + _TIP_COLUMNS
        missing = [c for c in required if c not in header]
        if missing:
            raise MeasuredDataError(f"{path}: row 1 (header) lacks the column(s) {missing}; it has {header}")
        robot, servo_cols = _servo_columns(header, path)
        order = SERVO_ORDER[robot]
        i_time, i_label = header.index("timestamp"), header.index("pattern_label")
        i_tip = [header.index(c) for c in _TIP_COLUMNS]
        i_disp = [servo_cols[s] for s in order]
        times, labels, disp, tip = [], [], [], []
        for row_no, row in enumerate(reader, start=2):
            if len(row) != len(header):
                raise MeasuredDataError(f"{path}: row {row_no} has {len(row)} columns, the header has {len(header)}")

            times.append(_number(path, header, row, row_no, i_time))
            labels.append(row[i_label].strip())
            disp.append([_number(path, header, row, row_no, j) for j in i_disp])
            tip.append([_number(path, header, row, row_no, j) for j in i_tip])
    if not labels:
        raise MeasuredDataError(f"{path}: no data rows after the header")
    return Recording(path=path, robot=robot, timestamps_s=np.array(times),
                     labels=tuple(labels), displacements_m=np.array(disp) * 1e-3,
                     tip_m=np.array(tip) * 1e-3, servo_ids=order)


def recording_files(data_dir: str | Path, robot: str) -> dict[str, Path]:
    """{'train', 'val', 'tendon_pull', 'keypoints'} -> file of ``robot`` ('ftdcr_v4' / 'ftdcr_v6')
    under ``data_dir`` (the ``opencr-ftdcr`` folder)."""
    folder = Path(data_dir) / f"sysid_{robot}"
    out = {}
    for kind in ("train", "val", "tendon_pull", "keypoints"):
        found = sorted(folder.glob(f"*_{kind}.csv"))
        if len(found) != 1:
            raise MeasuredDataError(f"expected one *_{kind}.csv in {folder}, found {[p.name for p in found]}")
        out[kind] = found[0]
    return out


@dataclass(frozen=True)
class TipScore:
    """Tip errors of a model on a recording [m]: rmse_raw, rmse_centered (mean offset
    removed), offset_m (3,) = mean(model - measured), and the robot length for percentages."""

    rmse_raw_m: float
    rmse_centered_m: float
    offset_m: np.ndarray
    length_m: float

    @property
    def raw_pct(self) -> float:
        return 100.0 * self.rmse_raw_m / self.length_m

    @property
    def centered_pct(self) -> float:
        return 100.0 * self.rmse_centered_m / self.length_m


def tip_rmse(model_tip_m, measured_tip_m, length_m: float) -> TipScore:
    """RMSE over rows of the tip error |model - measured|, (n, 3) each [m]::

        rmse_raw = sqrt(mean_i |e_i|^2),   rmse_centered = sqrt(mean_i |e_i - mean(e)|^2)
    """
    e = np.asarray(model_tip_m, dtype=float) - np.asarray(measured_tip_m, dtype=float)
    if e.ndim != 2 or e.shape[1] != 3 or not len(e):
        raise ValueError(f"expected (n, 3) tips, got shape {e.shape}")
    off = e.mean(axis=0)
    return TipScore(float(np.sqrt(np.mean(np.sum(e**2, axis=1)))),
                    float(np.sqrt(np.mean(np.sum((e - off) ** 2, axis=1)))), off, float(length_m))
