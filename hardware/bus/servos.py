"""The servo bus: six AX-12A servos (and the load-cell board) through the official dynamixel-sdk.

``ServoBus`` owns the ``PortHandler`` / ``PacketHandler(1.0)`` pair; the load-cell client
(``hardware.bus.loadcells``) shares them through ``bus.read_bytes`` / ``bus.write``. Reads go one
servo at a time (``GroupBulkRead`` is broken on protocol 1.0 in SDK 4.1.0 and protocol 1.0 has
no SYNC_READ); goals go out in one ``GroupSyncWrite``.

Failure policy:

- every failed transaction is counted by kind in ``error_counts``: ``timeout``
  (COMM_RX_TIMEOUT), ``corrupt`` (COMM_RX_CORRUPT), ``tx_fail``, ``port_busy``, ``other``, and
  per status error bit (``range``, ``instruction``, ``checksum``, ``overload`` ...);
- a read or a write that fails on the wire (no reply, corrupt reply, checksum error bit) is
  tried once more; a read that fails twice returns None (NaN in the array readers);
- status bits that mean "refused" (instruction, range, angle limit) raise ``BusError`` at once:
  retrying cannot help; the hardware alarm bits (voltage, overheating, overload) come with
  valid data: they are counted, kept in ``last_error_bits`` and do not fail the transaction;
- when more than ``error_threshold`` transactions in a row failed, on the bus or on one
  device (a dead servo among live ones), ``BusError`` is raised, naming the device, the
  address and the failures.

Positions are ticks 0-1023 over 0-300 degrees; ``ServoGeometry`` maps ticks to pulley angle
and tendon length change.
"""

from __future__ import annotations

import math
import numbers
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from dynamixel_sdk import (
    COMM_PORT_BUSY,
    COMM_RX_CORRUPT,
    COMM_RX_TIMEOUT,
    COMM_SUCCESS,
    COMM_TX_FAIL,
    GroupSyncWrite,
    PacketHandler,
    PortHandler,
)

from tdcr_twin.rig.ax12a import (  # noqa: F401  (the control table and geometry, re-exported for callers of this module)
    ADDR_CCW_ANGLE_LIMIT,
    ADDR_CCW_COMPLIANCE_MARGIN,
    ADDR_CCW_COMPLIANCE_SLOPE,
    ADDR_CW_ANGLE_LIMIT,
    ADDR_CW_COMPLIANCE_MARGIN,
    ADDR_CW_COMPLIANCE_SLOPE,
    ADDR_GOAL_POSITION,
    ADDR_ID,
    ADDR_MODEL_NUMBER,
    ADDR_MOVING_SPEED,
    ADDR_PRESENT_LOAD,
    ADDR_PRESENT_POSITION,
    ADDR_PRESENT_SPEED,
    ADDR_RETURN_DELAY,
    ADDR_STATUS_RETURN_LEVEL,
    ADDR_TORQUE_ENABLE,
    ADDR_TORQUE_LIMIT,
    AX12A_MODEL_NUMBER,
    RAD_PER_TICK,
    RANGE_RAD,
    TICKS_MAX,
)
from . import protocol as p

_REFUSED_BITS = p.ERR_INSTRUCTION | p.ERR_RANGE | p.ERR_ANGLE_LIMIT
_RETRY_BITS = p.ERR_CHECKSUM
_COMM_KINDS = {
    COMM_RX_TIMEOUT: "timeout",
    COMM_RX_CORRUPT: "corrupt",
    COMM_TX_FAIL: "tx_fail",
    COMM_PORT_BUSY: "port_busy",
}


class BusError(RuntimeError):
    """The bus failed: too many consecutive failures, or a device refused an instruction.

    ``device_id`` and ``address`` name the last transaction; ``failures`` lists the kinds of
    the failures that led here (e.g. ``["timeout", "timeout", "corrupt"]``).
    """

    def __init__(self, message: str, *, device_id: int, address: int | None, failures: Sequence[str]):
        super().__init__(message)
        self.device_id = device_id
        self.address = address
        self.failures = list(failures)


def _as_int(name: str, value, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not low <= int(value) <= high:
        raise ValueError(f"{name} must be an integer in [{low}, {high}], got {value!r}")
    return int(value)


@dataclass(frozen=True)
class ServoGeometry:
    """Maps of one tendon servo: ticks <-> pulley angle [rad] <-> tendon length change [m].

    ``pulley_radius_m`` > 0; ``zero_tick`` the tick (0-1023, may be fractional) at which the
    tendon has its reference length; ``direction`` +1 or -1, the sign of the winding: turning
    the pulley by +dtheta shortens the tendon by ``direction * r * dtheta``::

        theta = ticks * (300 deg / 1023)
        delta_length_m = -direction * r * (theta - theta_zero)
    """

    pulley_radius_m: float
    zero_tick: float
    direction: int = +1

    def __post_init__(self):
        r = self.pulley_radius_m
        if isinstance(r, bool) or not isinstance(r, numbers.Real) or not math.isfinite(r) or r <= 0:
            raise ValueError(f"pulley_radius_m must be a finite number > 0 [m], got {r!r}")
        z = self.zero_tick
        if isinstance(z, bool) or not isinstance(z, numbers.Real) or not 0 <= z <= TICKS_MAX:
            raise ValueError(f"zero_tick must be in [0, {TICKS_MAX}] ticks, got {z!r}")
        if self.direction not in (1, -1) or isinstance(self.direction, bool):
            raise ValueError(f"direction must be +1 or -1, got {self.direction!r}")

    @staticmethod
    def ticks_to_angle(ticks) -> np.ndarray | float:
        """Ticks (0-1023, scalar or array) -> angle [rad] (0 to 300 degrees)."""
        t = np.asarray(ticks, dtype=float)
        if not np.all(np.isfinite(t)) or np.any((t < 0) | (t > TICKS_MAX)):
            raise ValueError(f"ticks must be finite and in [0, {TICKS_MAX}], got {ticks!r}")
        out = t * RAD_PER_TICK
        return float(out) if out.ndim == 0 else out

    @staticmethod
    def angle_to_ticks(angle_rad) -> np.ndarray | float:
        """Angle [rad] (0 to 300 degrees) -> ticks (float; round before writing a goal)."""
        a = np.asarray(angle_rad, dtype=float)
        if not np.all(np.isfinite(a)) or np.any((a < -1e-12) | (a > RANGE_RAD + 1e-12)):
            raise ValueError(f"angle_rad must be finite and in [0, {RANGE_RAD:.6f}] rad, got {angle_rad!r}")
        out = np.clip(a / RAD_PER_TICK, 0.0, TICKS_MAX)
        return float(out) if out.ndim == 0 else out

    @property
    def zero_angle_rad(self) -> float:
        return self.zero_tick * RAD_PER_TICK

    def angle_to_length(self, angle_rad) -> np.ndarray | float:
        """Pulley angle [rad] -> tendon length change [m] (negative: shortened)."""
        a = np.asarray(angle_rad, dtype=float)
        out = -self.direction * self.pulley_radius_m * (a - self.zero_angle_rad)
        return float(out) if out.ndim == 0 else out

    def length_to_angle(self, delta_length_m) -> np.ndarray | float:
        """Tendon length change [m] -> pulley angle [rad] (inverse of ``angle_to_length``)."""
        d = np.asarray(delta_length_m, dtype=float)
        out = self.zero_angle_rad - d / (self.direction * self.pulley_radius_m)
        return float(out) if out.ndim == 0 else out

    def ticks_to_length(self, ticks) -> np.ndarray | float:
        """Ticks -> tendon length change [m]."""
        return self.angle_to_length(self.ticks_to_angle(ticks))

    def length_to_ticks(self, delta_length_m) -> np.ndarray | float:
        """Tendon length change [m] -> ticks (float); ValueError outside the 0-300 degree travel."""
        return self.angle_to_ticks(self.length_to_angle(delta_length_m))


class ServoBus:
    """The Dynamixel bus on a serial port (a USB adapter, or the emulator's pseudo-terminal).

    ``port`` device path; ``baud`` [bit/s]; ``servo_ids`` the tendon servos, tendon i+1 on
    ``servo_ids[i]`` (may be empty when only the load-cell board is used); ``error_threshold``
    consecutive failed transactions tolerated before ``BusError``.

    Use as a context manager (``with ServoBus(dev) as bus:``) or ``open()`` / ``close()``.
    One thread at a time: the SDK's port is not shared safely between threads.
    """

    def __init__(
        self,
        port: str,
        *,
        baud: int = 1_000_000,
        servo_ids: Sequence[int] = (1, 2, 3, 4, 5, 6),
        error_threshold: int = 4,
    ):
        if not isinstance(port, str) or not port:
            raise ValueError(f"port must be a device path such as /dev/ttyUSB0, got {port!r}")
        if not isinstance(baud, int) or baud <= 0:
            raise ValueError(f"baud must be a positive integer [bit/s], got {baud!r}")
        ids = tuple(servo_ids)
        for i in ids:
            _as_int("servo id", i, 0, p.MAX_DEVICE_ID)
        if len(set(ids)) != len(ids):
            raise ValueError(f"servo_ids must be distinct, got {ids}")
        _as_int("error_threshold", error_threshold, 0, 1000)
        self.port_name = port
        self.baud = baud
        self.servo_ids = tuple(int(i) for i in ids)
        self.error_threshold = int(error_threshold)
        self.port_handler: PortHandler | None = None
        self.packet_handler = PacketHandler(1.0)
        self.error_counts: Counter[str] = Counter()
        self.last_error_bits: dict[int, int] = {}
        self._recent: list[str] = []
        self._recent_by_device: dict[int, list[str]] = {}
        self._limits = {i: (0, TICKS_MAX) for i in self.servo_ids}

    # ----------------------------------------------------------- lifecycle
    def open(self) -> ServoBus:
        """Open the port at ``baud``; ConnectionError if it cannot be opened."""
        if self.port_handler is not None and self.port_handler.is_open:
            return self
        handler = PortHandler(self.port_name)
        try:
            ok = handler.setBaudRate(self.baud)  # opens the port at that baud
        except Exception as exc:  # pyserial raises SerialException (an OSError subclass)
            raise ConnectionError(f"cannot open servo bus {self.port_name}: {exc}") from exc
        if not ok:
            raise ConnectionError(f"cannot open servo bus {self.port_name} at {self.baud} bit/s")
        self.port_handler = handler
        return self

    def close(self) -> None:
        """Close the port (the servos keep their last state: call ``torque_off_all`` first)."""
        if self.port_handler is not None and self.port_handler.is_open:
            self.port_handler.closePort()
        self.port_handler = None

    def __enter__(self) -> ServoBus:
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def is_open(self) -> bool:
        return self.port_handler is not None and self.port_handler.is_open

    def _port(self) -> PortHandler:
        if not self.is_open:
            raise RuntimeError(f"servo bus {self.port_name} is not open: call open() or use it as a context manager")
        return self.port_handler

    # ------------------------------------------------------ failure accounting
    def _record(self, device_id: int, address: int | None, result: int, error: int, *, check: bool) -> str | None:
        """Account one transaction; return the failure kind, None on success."""
        kind = None
        if result != COMM_SUCCESS:
            kind = _COMM_KINDS.get(result, "other")
            self.error_counts[kind] += 1
        elif error:
            self.last_error_bits[device_id] = error
            for name in p.error_names(error):
                self.error_counts[name] += 1
            if error & _REFUSED_BITS:
                raise BusError(
                    f"{self.port_name}: device {device_id} refused the instruction at address {address} "
                    f"(status error {', '.join(p.error_names(error))})",
                    device_id=device_id,
                    address=address,
                    failures=p.error_names(error & _REFUSED_BITS),
                )
            if error & _RETRY_BITS:
                kind = "checksum"
        else:
            self.last_error_bits.pop(device_id, None)
        if kind is None:
            self._recent.clear()
            self._recent_by_device.pop(device_id, None)
            return None
        self._recent.append(kind)
        mine = self._recent_by_device.setdefault(device_id, [])
        mine.append(kind)
        # one dead device among live ones: its own failures in a row count as well (the
        # others' successes would otherwise reset the bus-wide count every cycle)
        if check and (len(self._recent) > self.error_threshold or len(mine) > self.error_threshold):
            failures = list(mine) if len(mine) > self.error_threshold else list(self._recent)
            self._recent.clear()
            self._recent_by_device.pop(device_id, None)
            summary = ", ".join(f"{k} x{n}" for k, n in Counter(failures).items())
            raise BusError(
                f"{self.port_name}: device {device_id} address {address}: {len(failures)} consecutive "
                f"failures ({summary}), more than error_threshold={self.error_threshold}",
                device_id=device_id,
                address=address,
                failures=failures,
            )
        return kind

    @property
    def consecutive_failures(self) -> int:
        """Failed transactions since the last success."""
        return len(self._recent)

    @property
    def recent_failures(self) -> list[str]:
        """Kinds of the failures since the last success (a copy)."""
        return list(self._recent)

    # --------------------------------------------------------- generic access
    def read_bytes(self, device_id: int, address: int, length: int, *, check: bool = True) -> bytes | None:
        """READ ``length`` bytes from ``address`` of one device; one retry; None if both failed.

        ``check=False`` never raises the threshold BusError (used by shutdown paths).
        """
        _as_int("device id", device_id, 0, p.MAX_DEVICE_ID)
        _as_int("address", address, 0, 255)
        _as_int("length", length, 1, p.MAX_PACKET_BYTES - 6)
        port = self._port()
        for _ in range(2):
            data, result, error = self.packet_handler.readTxRx(port, device_id, address, length)
            if result == COMM_SUCCESS and len(data) != length:
                # a late status packet of an earlier request from the same device (the SDK
                # matches replies by ID only): the wrong reply, never data to decode
                result = COMM_RX_CORRUPT
            if self._record(device_id, address, result, error, check=check) is None:
                return bytes(data)
        return None

    def read(self, device_id: int, address: int, size: int, *, signed: bool = False, check: bool = True) -> int | None:
        """Read a ``size``-byte (1, 2 or 4) little-endian register; None if the read failed twice."""
        if size not in (1, 2, 4):
            raise ValueError(f"size must be 1, 2 or 4 bytes, got {size!r}")
        data = self.read_bytes(device_id, address, size, check=check)
        return None if data is None else int.from_bytes(data, "little", signed=signed)

    def write_bytes(self, device_id: int, address: int, data: bytes, *, check: bool = True) -> bool:
        """WRITE ``data`` at ``address`` of one device (or 0xFE: broadcast, unacknowledged).

        One retry on a wire failure; returns whether the device acknowledged the write.
        """
        _as_int("device id", device_id, 0, p.BROADCAST_ID)
        _as_int("address", address, 0, 255)
        data = bytes(data)
        if not data:
            raise ValueError("write_bytes needs at least one byte")
        port = self._port()
        if device_id == p.BROADCAST_ID:
            result = self.packet_handler.writeTxOnly(port, device_id, address, len(data), list(data))
            if result != COMM_SUCCESS:
                self._record(device_id, address, result, 0, check=check)
                return False
            return True
        for _ in range(2):
            result, error = self.packet_handler.writeTxRx(port, device_id, address, len(data), list(data))
            if self._record(device_id, address, result, error, check=check) is None:
                return True
        return False

    def write(self, device_id: int, address: int, size: int, value: int, *, check: bool = True) -> bool:
        """Write a ``size``-byte (1, 2 or 4) little-endian register; returns whether acknowledged."""
        if size not in (1, 2, 4):
            raise ValueError(f"size must be 1, 2 or 4 bytes, got {size!r}")
        _as_int("value", value, -(1 << (8 * size - 1)), (1 << (8 * size)) - 1)
        data = int(value).to_bytes(size, "little", signed=int(value) < 0)
        return self.write_bytes(device_id, address, data, check=check)

    # ------------------------------------------------------------------ servos
    def ping(self, device_id: int) -> int:
        """PING one device; its model number (12 for an AX-12A). BusError if it does not answer."""
        _as_int("device id", device_id, 0, p.MAX_DEVICE_ID)
        port = self._port()
        failures = []
        for _ in range(2):
            try:
                model, result, error = self.packet_handler.ping(port, device_id)
            except IndexError:  # the SDK indexes a reply too short to be the model number's
                model, result, error = 0, COMM_RX_CORRUPT, 0
            kind = self._record(device_id, ADDR_MODEL_NUMBER, result, error, check=True)
            if kind is None:
                return int(model)
            failures.append(kind)
        raise BusError(
            f"{self.port_name}: device {device_id} does not answer PING ({', '.join(failures)})",
            device_id=device_id,
            address=None,
            failures=failures,
        )

    def ping_all(self) -> dict[int, int]:
        """PING every servo; ``{id: model number}``. BusError names the first silent servo."""
        return {i: self.ping(i) for i in self.servo_ids}

    def _ids(self, ids: Iterable[int] | None) -> tuple[int, ...]:
        if ids is None:
            return self.servo_ids
        out = tuple(ids)
        for i in out:
            if i not in self.servo_ids:
                raise ValueError(f"servo {i} is not on this bus (servo_ids={self.servo_ids})")
        return out

    def configure(
        self,
        *,
        angle_limits: tuple[int, int] | Mapping[int, tuple[int, int]] = (0, TICKS_MAX),
        torque_limit: int = 1023,
        compliance_margin: int = 1,
        compliance_slope: int = 32,
        moving_speed: int = 0,
        return_delay: int = 0,
    ) -> None:
        """Write the working configuration to every servo and remember the angle limits.

        ``angle_limits`` ``(cw, ccw)`` ticks for all servos or ``{id: (cw, ccw)}``: the tendon
        travel (cw < ccw, not both 0, which would be wheel mode); ``torque_limit`` 0-1023
        (0.1 % units); compliance margins (0-255 ticks) and slopes (0-254) both directions;
        ``moving_speed`` 0-1023 (0.111 rpm units, 0 = fastest); ``return_delay`` 0-254 (2 us
        units; 0 for a fast bus). Raises BusError if a servo does not acknowledge a write.
        """
        limits = {}
        for i in self.servo_ids:
            pair = angle_limits[i] if isinstance(angle_limits, Mapping) else angle_limits
            cw, ccw = (_as_int(f"servo {i} CW angle limit", pair[0], 0, TICKS_MAX),
                       _as_int(f"servo {i} CCW angle limit", pair[1], 0, TICKS_MAX))
            if cw >= ccw:
                raise ValueError(f"servo {i}: CW angle limit {cw} must be below the CCW limit {ccw} (joint mode)")
            limits[i] = (cw, ccw)
        settings = [
            (ADDR_RETURN_DELAY, 1, _as_int("return_delay", return_delay, 0, 254)),
            (ADDR_TORQUE_LIMIT, 2, _as_int("torque_limit", torque_limit, 0, 1023)),
            (ADDR_CW_COMPLIANCE_MARGIN, 1, _as_int("compliance_margin", compliance_margin, 0, 255)),
            (ADDR_CCW_COMPLIANCE_MARGIN, 1, compliance_margin),
            (ADDR_CW_COMPLIANCE_SLOPE, 1, _as_int("compliance_slope", compliance_slope, 0, 254)),
            (ADDR_CCW_COMPLIANCE_SLOPE, 1, compliance_slope),
            (ADDR_MOVING_SPEED, 2, _as_int("moving_speed", moving_speed, 0, 1023)),
        ]
        for i in self.servo_ids:
            cw, ccw = limits[i]
            for address, size, value in [(ADDR_CW_ANGLE_LIMIT, 2, cw), (ADDR_CCW_ANGLE_LIMIT, 2, ccw), *settings]:
                if not self.write(i, address, size, value):
                    raise BusError(
                        f"{self.port_name}: servo {i} did not acknowledge the write of {value} at address {address}",
                        device_id=i,
                        address=address,
                        failures=self.recent_failures,
                    )
            self._limits[i] = (cw, ccw)

    @property
    def angle_limits(self) -> dict[int, tuple[int, int]]:
        """Goal limits ``{id: (cw, ccw)}`` [ticks] that ``write_goals`` enforces."""
        return dict(self._limits)

    def torque(self, on: bool, ids: Iterable[int] | None = None) -> None:
        """Torque enable (address 24) on or off, servo by servo; BusError if one does not acknowledge."""
        for i in self._ids(ids):
            if not self.write(i, ADDR_TORQUE_ENABLE, 1, 1 if on else 0):
                raise BusError(
                    f"{self.port_name}: servo {i} did not acknowledge torque {'on' if on else 'off'}",
                    device_id=i,
                    address=ADDR_TORQUE_ENABLE,
                    failures=self.recent_failures,
                )

    def torque_off_all(self, *, attempts: int = 3, raise_on_failure: bool = True) -> dict[int, bool]:
        """Torque off everywhere, best effort: broadcast WRITE of 0 to address 24, then verify.

        Each servo is read back (``attempts`` reads); if it does not read 0 it gets its own
        write and is read again. Every servo is tried before anything is raised. Returns
        ``{id: verified}``; with ``raise_on_failure`` a BusError lists the unverified servos.
        """
        verified = {i: False for i in self.servo_ids}
        port = self.port_handler
        if port is not None:
            # an interrupted transaction (a signal, an exception inside the SDK) leaves the
            # port marked busy, and the SDK would refuse the broadcast with COMM_PORT_BUSY
            port.is_using = False
            try:
                port.clearPort()
            except Exception:  # noqa: BLE001 - a port that cannot be flushed may still write
                pass
        for _ in range(3):  # the broadcast has no answer to confirm it: send it more than once
            try:
                self.write_bytes(p.BROADCAST_ID, ADDR_TORQUE_ENABLE, b"\x00", check=False)
            except Exception:  # noqa: BLE001 - keep going: the per-servo path below still runs
                pass
        for i in self.servo_ids:
            for _ in range(max(1, attempts)):
                try:
                    value = self.read(i, ADDR_TORQUE_ENABLE, 1, check=False)
                    if value == 0:
                        verified[i] = True
                        break
                    self.write(i, ADDR_TORQUE_ENABLE, 1, 0, check=False)
                except Exception:  # noqa: BLE001 - best effort, every servo is tried
                    continue
        failed = [i for i, ok in verified.items() if not ok]
        if failed and raise_on_failure:
            raise BusError(
                f"{self.port_name}: torque off not verified on servos {failed}",
                device_id=failed[0],
                address=ADDR_TORQUE_ENABLE,
                failures=[f"servo {i} unverified" for i in failed],
            )
        return verified

    def write_goals(self, ticks) -> None:
        """One GroupSyncWrite of the goal positions (address 30) of every servo.

        ``ticks`` (n_servos,) integers (integral floats accepted), each inside the servo's
        angle limits ([cw, ccw] from ``configure``, 0-1023 before it). ValueError names the
        first offending servo; nothing is sent then.
        """
        values = np.asarray(ticks)
        if values.shape != (len(self.servo_ids),):
            raise ValueError(f"ticks must have shape ({len(self.servo_ids)},), got {values.shape}")
        goals = {}
        for servo_id, value in zip(self.servo_ids, values.tolist(), strict=True):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"servo {servo_id}: goal {value!r} is not a number of ticks")
            if not math.isfinite(value) or value != int(value):
                raise ValueError(f"servo {servo_id}: goal {value!r} is not an integer number of ticks")
            cw, ccw = self._limits[servo_id]
            if not cw <= int(value) <= ccw:
                raise ValueError(f"servo {servo_id}: goal {int(value)} ticks outside its angle limits [{cw}, {ccw}]")
            goals[servo_id] = int(value)
        group = GroupSyncWrite(self._port(), self.packet_handler, ADDR_GOAL_POSITION, 2)
        for servo_id, value in goals.items():
            group.addParam(servo_id, [value & 0xFF, value >> 8])
        result = group.txPacket()
        self._record(p.BROADCAST_ID, ADDR_GOAL_POSITION, result, 0, check=True)

    def _read_all(self, address: int, decode) -> np.ndarray:
        out = np.full(len(self.servo_ids), np.nan)
        for k, servo_id in enumerate(self.servo_ids):
            value = self.read(servo_id, address, 2)
            if value is not None:
                out[k] = decode(value)
        return out

    def read_positions(self) -> np.ndarray:
        """Present positions (n_servos,) [ticks, float]; NaN where a servo failed twice."""
        return self._read_all(ADDR_PRESENT_POSITION, float)

    def read_loads(self) -> np.ndarray:
        """Present loads (n_servos,) signed, 0.1 % of max torque a unit (-1023..1023).

        Bit 10 of the register is the direction: set = CW, returned negative. The load is the
        servo's own estimate, not a force. NaN where a servo failed twice.
        """
        return self._read_all(ADDR_PRESENT_LOAD, decode_signed_magnitude)

    def read_speeds(self) -> np.ndarray:
        """Present speeds (n_servos,) signed, 0.111 rpm a unit, CW negative; NaN on failure."""
        return self._read_all(ADDR_PRESENT_SPEED, decode_signed_magnitude)


def decode_signed_magnitude(value: int) -> float:
    """AX-12A load/speed register (magnitude in bits 0-9, bit 10 set = CW) -> signed value, CW < 0."""
    magnitude = value & 0x3FF
    return float(-magnitude if value & 0x400 else magnitude)
