"""The load-cell board: six tendon tension cells as a Protocol 1.0 device on the servo bus.

The control table is specified in ``hardware/PROTOCOL.md`` (model number 0x7443, default ID
100). ``LoadCellBoard.read()`` fetches the whole sample block (46 bytes at address 32) with
ONE READ instruction, so sequence number, timestamp, status and all six cells belong to the
same conversion.

Tensions come either from the board's own registers (0.01 N units, tared by the board) or,
when a host ``Calibration`` is given, from the raw counts::

    tension_n[i] = (raw_counts[i] - offset_counts[i]) * gain_n_per_count[i]

``Calibration.from_measurements`` computes offset and gain from a tare (no load) and a known
weight hung on each cell in turn; ``calibrate_main`` is the command line for it
(``python -m hardware.calibrate loadcells --port DEV --known-n 9.81 --out FILE``).
"""

from __future__ import annotations

import argparse
import json
import math
import struct
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .servos import BusError, ServoBus

N_CELLS = 6
MODEL_NUMBER = 0x7443  # 29763, the tdcr-twin load-cell board
DEFAULT_ID = 100

ADDR_MODEL_NUMBER = 0
ADDR_FIRMWARE = 2
ADDR_RETURN_DELAY = 5
ADDR_TARE = 24
ADDR_WATCHDOG_MS = 26
ADDR_STALE_TIMEOUT_MS = 28
ADDR_OVER_LIMIT_THRESHOLD = 30
ADDR_SAMPLE = 32
SAMPLE_LENGTH = 46
TENSION_SCALE_N = 0.01  # N per tension register unit
OVER_LIMIT_SCALE_N = 0.1  # N per over-limit threshold unit

STATUS_STALE = 0x01
STATUS_SATURATED = 0x02
STATUS_OVER_LIMIT = 0x04
STATUS_WATCHDOG = 0x08

# sequence u16, timestamp u32, status u8, saturated mask u8, over-limit mask u8, reserved u8,
# six tensions int16 (0.01 N), six raw counts int32
_SAMPLE_STRUCT = struct.Struct("<HIBBBx6h6i")
assert _SAMPLE_STRUCT.size == SAMPLE_LENGTH

CALIBRATION_FORMAT = "tdcr-twin/loadcell-calibration/1"


def _frozen(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


def _mask_bits(mask: int) -> np.ndarray:
    return _frozen(np.array([bool(mask >> i & 1) for i in range(N_CELLS)]))


@dataclass(frozen=True, eq=False)
class LoadCellSample:
    """One conversion of the six cells, as read from the board.

    ``sequence`` 0-65535 (increments per new sample, wraps); ``timestamp_us`` board time [us]
    (wraps at 2**32); status flags (see PROTOCOL.md); ``saturated_cells`` / ``over_limit_cells``
    (6,) bool; ``tensions_n`` (6,) [N] (host calibration if any, else the board's registers);
    ``board_tensions_n`` (6,) [N] the board's registers; ``raw_counts`` (6,) int ADC counts;
    ``host_time_s`` ``time.monotonic()`` when the reply arrived.
    """

    sequence: int
    timestamp_us: int
    stale: bool
    saturated: bool
    over_limit: bool
    watchdog: bool
    saturated_cells: np.ndarray
    over_limit_cells: np.ndarray
    tensions_n: np.ndarray
    board_tensions_n: np.ndarray
    raw_counts: np.ndarray
    host_time_s: float

    @property
    def ok(self) -> bool:
        """No status flag set."""
        return not (self.stale or self.saturated or self.over_limit or self.watchdog)


def decode_sample(data: bytes, *, calibration: Calibration | None = None, host_time_s: float = 0.0) -> LoadCellSample:
    """Decode the 46-byte sample block (address 32-77) into a ``LoadCellSample``."""
    if len(data) != SAMPLE_LENGTH:
        raise ValueError(f"sample block must be {SAMPLE_LENGTH} bytes, got {len(data)}")
    fields = _SAMPLE_STRUCT.unpack(bytes(data))
    sequence, timestamp_us, status, sat_mask, over_mask = fields[:5]
    board = np.array(fields[5:11], dtype=float) * TENSION_SCALE_N
    raw = np.array(fields[11:17], dtype=np.int64)
    tensions = calibration.tensions_n(raw) if calibration is not None else board.copy()
    return LoadCellSample(
        sequence=sequence,
        timestamp_us=timestamp_us,
        stale=bool(status & STATUS_STALE),
        saturated=bool(status & STATUS_SATURATED),
        over_limit=bool(status & STATUS_OVER_LIMIT),
        watchdog=bool(status & STATUS_WATCHDOG),
        saturated_cells=_mask_bits(sat_mask),
        over_limit_cells=_mask_bits(over_mask),
        tensions_n=_frozen(tensions),
        board_tensions_n=_frozen(board),
        raw_counts=_frozen(raw),
        host_time_s=host_time_s,
    )


@dataclass(frozen=True, eq=False)
class Calibration:
    """Per-cell linear calibration: ``tension_n = (raw - offset_counts) * gain_n_per_count``.

    ``offset_counts`` (6,) raw counts at zero load; ``gain_n_per_count`` (6,) [N/count],
    finite and non-zero (negative for a cell wired the other way round).
    """

    offset_counts: np.ndarray
    gain_n_per_count: np.ndarray
    known_n: float | None = field(default=None, compare=False)

    def __post_init__(self):
        for name in ("offset_counts", "gain_n_per_count"):
            arr = np.array(getattr(self, name), dtype=float).reshape(-1)
            if arr.shape != (N_CELLS,):
                raise ValueError(f"{name} must have {N_CELLS} values, got shape {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} must be finite, got {arr}")
            object.__setattr__(self, name, _frozen(arr))
        if np.any(self.gain_n_per_count == 0):
            raise ValueError(f"gain_n_per_count must be non-zero, got {self.gain_n_per_count}")

    def tensions_n(self, raw_counts) -> np.ndarray:
        """Raw counts (6,) -> tensions (6,) [N]."""
        raw = np.asarray(raw_counts, dtype=float)
        return (raw - self.offset_counts) * self.gain_n_per_count

    @classmethod
    def from_measurements(cls, zero_counts, loaded_counts, known_n: float, *, min_span_counts: float = 10.0):
        """Offset and gain from the counts with no load and with ``known_n`` [N] on each cell.

        ``zero_counts`` (6,) mean raw counts unloaded; ``loaded_counts`` (6,) mean raw counts of
        cell i with the known weight on cell i; the loaded and unloaded counts of a cell must
        differ by at least ``min_span_counts`` (a cell that did not respond).
        """
        if not (isinstance(known_n, (int, float)) and math.isfinite(known_n) and known_n > 0):
            raise ValueError(f"known_n must be a finite force > 0 [N], got {known_n!r}")
        zero = np.asarray(zero_counts, dtype=float).reshape(-1)
        loaded = np.asarray(loaded_counts, dtype=float).reshape(-1)
        for name, arr in (("zero_counts", zero), ("loaded_counts", loaded)):
            if arr.shape != (N_CELLS,) or not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} must be {N_CELLS} finite values, got {arr}")
        span = loaded - zero
        weak = [i + 1 for i in range(N_CELLS) if abs(span[i]) < min_span_counts]
        if weak:
            raise ValueError(
                f"cells {weak}: loaded and unloaded counts differ by less than {min_span_counts} counts "
                f"(spans {span.tolist()}); was the weight on the cell?"
            )
        return cls(zero, float(known_n) / span, known_n=float(known_n))

    def to_dict(self) -> dict:
        out = {
            "format": CALIBRATION_FORMAT,
            "cells": N_CELLS,
            "offset_counts": self.offset_counts.tolist(),
            "gain_n_per_count": self.gain_n_per_count.tolist(),
        }
        if self.known_n is not None:
            out["known_n"] = self.known_n
        return out

    def save(self, path) -> Path:
        """Write the calibration as JSON (with the format tag); returns the path."""
        path = Path(path)
        path.write_text(json.dumps(self.to_dict(), indent=2) + "\n")
        return path

    @classmethod
    def load(cls, path) -> Calibration:
        """Read a calibration file; ValueError naming the file and the field when it is malformed."""
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as exc:
            raise ValueError(f"{path}: cannot read the calibration file: {exc}") from exc

        def reject_constant(name):
            raise ValueError(f"non-finite number {name}")

        try:
            doc = json.loads(text, parse_constant=reject_constant)
        except ValueError as exc:
            raise ValueError(f"{path}: not a valid JSON calibration file: {exc}") from exc
        if not isinstance(doc, dict):
            raise ValueError(f"{path}: expected a JSON object, got {type(doc).__name__}")
        if doc.get("format") != CALIBRATION_FORMAT:
            raise ValueError(f"{path}: field 'format' must be {CALIBRATION_FORMAT!r}, got {doc.get('format')!r}")
        values = {}
        for name in ("offset_counts", "gain_n_per_count"):
            if name not in doc:
                raise ValueError(f"{path}: missing field {name!r}")
            seq = doc[name]
            if not isinstance(seq, list) or len(seq) != N_CELLS:
                raise ValueError(f"{path}: field {name!r} must be a list of {N_CELLS} numbers, got {seq!r}")
            for k, v in enumerate(seq):
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise ValueError(f"{path}: field {name!r}[{k}] must be a finite number, got {v!r}")
            values[name] = seq
        if any(v == 0 for v in values["gain_n_per_count"]):
            raise ValueError(f"{path}: field 'gain_n_per_count' must be non-zero, got {values['gain_n_per_count']}")
        known = doc.get("known_n")
        if known is not None and (isinstance(known, bool) or not isinstance(known, (int, float))):
            raise ValueError(f"{path}: field 'known_n' must be a number, got {known!r}")
        return cls(np.array(values["offset_counts"]), np.array(values["gain_n_per_count"]), known_n=known)


class LoadCellBoard:
    """Client of the load-cell board on a ``ServoBus`` (shares its port and failure accounting).

    ``board_id`` 0-253 (default 100); ``calibration`` a host ``Calibration`` or None (use the
    board's tension registers).
    """

    def __init__(self, bus: ServoBus, board_id: int = DEFAULT_ID, calibration: Calibration | None = None):
        if not isinstance(bus, ServoBus):
            raise ValueError(f"bus must be a hardware.bus.servos.ServoBus, got {type(bus).__name__}")
        if isinstance(board_id, bool) or not isinstance(board_id, int) or not 0 <= board_id <= 253:
            raise ValueError(f"board_id must be an integer in [0, 253], got {board_id!r}")
        if board_id in bus.servo_ids:
            raise ValueError(f"board_id {board_id} is also a servo ID on this bus {bus.servo_ids}")
        if calibration is not None and not isinstance(calibration, Calibration):
            raise ValueError(f"calibration must be a Calibration or None, got {type(calibration).__name__}")
        self.bus = bus
        self.board_id = board_id
        self.calibration = calibration

    def _read_register(self, address: int, size: int) -> int:
        value = self.bus.read(self.board_id, address, size)
        if value is None:
            raise BusError(
                f"load-cell board {self.board_id}: read of address {address} failed twice",
                device_id=self.board_id,
                address=address,
                failures=self.bus.recent_failures,
            )
        return value

    def _write_register(self, address: int, size: int, value: int) -> None:
        if not self.bus.write(self.board_id, address, size, value):
            raise BusError(
                f"load-cell board {self.board_id}: write of {value} to address {address} not acknowledged",
                device_id=self.board_id,
                address=address,
                failures=self.bus.recent_failures,
            )

    def model_number(self) -> int:
        """Model number register (0x7443 for this board)."""
        return self._read_register(ADDR_MODEL_NUMBER, 2)

    def firmware_version(self) -> int:
        return self._read_register(ADDR_FIRMWARE, 1)

    def check(self) -> None:
        """Raise ConnectionError unless the device at ``board_id`` is a load-cell board."""
        model = self.model_number()
        if model != MODEL_NUMBER:
            raise ConnectionError(
                f"device {self.board_id} has model number {model}, not the load-cell board's {MODEL_NUMBER}"
            )

    def read(self) -> LoadCellSample | None:
        """The current sample from ONE READ of the 46-byte sample block; None if it failed twice.

        The bus counts the failures and raises BusError past its threshold.
        """
        data = self.bus.read_bytes(self.board_id, ADDR_SAMPLE, SAMPLE_LENGTH)
        if data is None:
            return None
        return decode_sample(data, calibration=self.calibration, host_time_s=time.monotonic())

    def tare(self, mask: int = 0x3F, *, timeout_s: float = 1.0) -> None:
        """Zero the board's tension registers of the cells in ``mask`` (bit i = cell i + 1).

        Waits until the board has applied it (the tare register reads 0); TimeoutError after
        ``timeout_s``. Raw counts and a host calibration are not affected.
        """
        if isinstance(mask, bool) or not isinstance(mask, int) or not 1 <= mask <= 0x3F:
            raise ValueError(f"mask must be an integer in [1, 0x3F], got {mask!r}")
        self._write_register(ADDR_TARE, 1, mask)
        deadline = time.monotonic() + timeout_s
        while True:
            if self._read_register(ADDR_TARE, 1) == 0:
                return
            if time.monotonic() > deadline:
                raise TimeoutError(
                    f"load-cell board {self.board_id}: tare of mask {mask:#04x} not applied in {timeout_s} s"
                )
            time.sleep(0.002)

    def set_watchdog_ms(self, ms: int) -> None:
        """Watchdog timeout [ms] (0 disables, max 60000): the board flags a host that stops reading."""
        if isinstance(ms, bool) or not isinstance(ms, int) or not 0 <= ms <= 60000:
            raise ValueError(f"watchdog timeout must be an integer in [0, 60000] ms, got {ms!r}")
        self._write_register(ADDR_WATCHDOG_MS, 2, ms)

    def set_return_delay(self, units: int = 0) -> None:
        """Return delay register (2 us units, 0-254); 0 for a fast bus."""
        if isinstance(units, bool) or not isinstance(units, int) or not 0 <= units <= 254:
            raise ValueError(f"return delay must be an integer in [0, 254] (2 us units), got {units!r}")
        self._write_register(ADDR_RETURN_DELAY, 1, units)

    def average_raw(self, n_samples: int, *, timeout_s: float = 5.0) -> np.ndarray:
        """Mean raw counts (6,) over ``n_samples`` distinct samples (new sequence numbers).

        RuntimeError if the sequence stops advancing or a sample is saturated.
        """
        if isinstance(n_samples, bool) or not isinstance(n_samples, int) or n_samples < 1:
            raise ValueError(f"n_samples must be a positive integer, got {n_samples!r}")
        samples = []
        last = None
        deadline = time.monotonic() + timeout_s
        while len(samples) < n_samples:
            if time.monotonic() > deadline:
                raise RuntimeError(
                    f"load-cell board {self.board_id}: only {len(samples)} of {n_samples} new samples in "
                    f"{timeout_s} s (sequence not advancing)"
                )
            sample = self.read()
            if sample is None or sample.sequence == last:
                time.sleep(0.0005)
                continue
            last = sample.sequence
            if sample.saturated:
                cells = (np.flatnonzero(sample.saturated_cells) + 1).tolist()
                raise RuntimeError(f"load-cell board {self.board_id}: saturated cells {cells}")
            samples.append(sample.raw_counts)
        return np.mean(samples, axis=0)


def calibrate_main(
    argv: Sequence[str] | None = None,
    *,
    prompt: Callable[[str], object] = input,
    echo: Callable[[str], object] = print,
) -> int:
    """``python -m hardware.calibrate loadcells --port DEV --known-n 9.81 --out FILE``.

    Tare with no load, then the known weight on each cell in turn; each step averages
    ``--samples`` distinct samples. ``prompt`` (blocking until the operator is ready) and
    ``echo`` are injectable for tests. Returns the exit status.
    """
    parser = argparse.ArgumentParser(prog="python -m hardware.calibrate", description="Calibrate rig sensors.")
    sub = parser.add_subparsers(dest="what", required=True)
    lc = sub.add_parser("loadcells", help="per-cell offset and gain of the load-cell board")
    lc.add_argument("--port", required=True, help="serial device, e.g. /dev/ttyUSB0")
    lc.add_argument("--baud", type=int, default=1_000_000, help="bit/s (default 1000000)")
    lc.add_argument("--board-id", type=int, default=DEFAULT_ID, help="board ID (default 100)")
    lc.add_argument("--known-n", type=float, required=True, help="weight of the known mass [N], e.g. 9.81")
    lc.add_argument("--samples", type=int, default=50, help="samples averaged per step (default 50)")
    lc.add_argument("--timeout-s", type=float, default=10.0, help="time allowed per step [s]")
    lc.add_argument("--out", required=True, help="calibration JSON to write")
    args = parser.parse_args(argv)

    if not (math.isfinite(args.known_n) and args.known_n > 0):
        parser.error(f"--known-n must be a positive force in N, got {args.known_n}")
    if args.samples < 1:
        parser.error(f"--samples must be >= 1, got {args.samples}")
    try:
        with ServoBus(args.port, baud=args.baud, servo_ids=()) as bus:
            board = LoadCellBoard(bus, args.board_id)
            board.check()
            prompt("Remove every load from the six cells, then press Enter: ")
            zero = board.average_raw(args.samples, timeout_s=args.timeout_s)
            echo(f"zero counts: {np.round(zero, 1).tolist()}")
            loaded = np.empty(N_CELLS)
            for i in range(N_CELLS):
                prompt(f"Hang the known weight ({args.known_n} N) on cell {i + 1} only, then press Enter: ")
                loaded[i] = board.average_raw(args.samples, timeout_s=args.timeout_s)[i]
                echo(f"cell {i + 1}: {loaded[i]:.1f} counts")
            calibration = Calibration.from_measurements(zero, loaded, args.known_n)
    except (BusError, ConnectionError, RuntimeError, ValueError) as exc:
        echo(f"calibration failed: {exc}")
        return 1
    path = calibration.save(args.out)
    echo(f"gains [N/count]: {calibration.gain_n_per_count.tolist()}")
    echo(f"wrote {path}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(calibrate_main())
