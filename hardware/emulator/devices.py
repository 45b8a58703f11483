"""Emulated Protocol 1.0 devices: the AX-12A servo and the load-cell board, with their control tables.

A device is its memory (a ``bytearray``, little-endian like the hardware) plus per-register
access rules, and answers instructions as the firmware would (``handle``). The bus
(``hardware.emulator.bus``) owns the wire; the physics side (the twin) reads the commands and
writes the measured state through the small accessors of each class. Every access takes the
``threading.RLock`` given to the constructor, shared with the physics thread.

Write rules (the whole instruction is refused, nothing written, when any rule fails):

- a byte of a read-only register, or of a reserved address, in the written span: error bit 6
  (instruction);
- a span running past the end of the table: error bit 3 (range);
- a register value outside its range after the write: error bit 3 (range);
- AX-12A goal position outside [CW angle limit, CCW angle limit] (not in wheel mode): bit 1;
- EEPROM while the AX-12A lock register is 1: bit 6.

Status return level (address 16): 0 answers PING only, 1 PING and READ, 2 every instruction.
The return delay (address 5, 2 us units) is applied by the bus before it sends the answer.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tdcr_twin.rig import ax12a as ax
from hardware.bus import protocol as p


@dataclass(frozen=True)
class Register:
    """One control-table item: ``size`` bytes at ``address``, unsigned unless ``signed``.

    ``access`` is ``"R"`` or ``"RW"``; ``low``/``high`` bound the values a host may write.
    """

    name: str
    address: int
    size: int
    access: str
    initial: int = 0
    low: int = 0
    high: int | None = None
    eeprom: bool = False
    signed: bool = False

    def __post_init__(self):
        if self.size not in (1, 2, 4):
            raise ValueError(f"register {self.name}: size must be 1, 2 or 4 bytes, got {self.size}")
        if self.access not in ("R", "RW"):
            raise ValueError(f"register {self.name}: access must be 'R' or 'RW', got {self.access!r}")

    @property
    def writable(self) -> bool:
        return self.access == "RW"

    @property
    def max_value(self) -> int:
        if self.high is not None:
            return self.high
        return (1 << (8 * self.size - 1)) - 1 if self.signed else (1 << (8 * self.size)) - 1


def baud_from_code(code: int) -> float:
    """Dynamixel baud-rate register code -> bit/s (2 Mbps / (code + 1)); 1 is 1 Mbps."""
    return 2_000_000.0 / (code + 1)


class Device:
    """Base of the emulated devices: memory, access rules and the Protocol 1.0 instructions.

    Subclasses give ``TABLE`` (registers), ``TABLE_SIZE`` (bytes of the control table) and
    ``FACTORY_ID``; ``device_id`` 0-253; ``lock`` is the RLock shared with the physics thread
    (a new one when None).
    """

    TABLE: tuple[Register, ...] = ()
    TABLE_SIZE = 0
    FACTORY_ID = 1
    ADDR_ID = 3
    ADDR_BAUD = 4
    ADDR_RETURN_DELAY = 5
    ADDR_STATUS_RETURN_LEVEL = 16

    def __init__(self, device_id: int, *, lock: threading.RLock | None = None):
        if isinstance(device_id, bool) or not isinstance(device_id, int) or not 0 <= device_id <= p.MAX_DEVICE_ID:
            raise ValueError(f"device id must be an integer in [0, {p.MAX_DEVICE_ID}], got {device_id!r}")
        self.lock = lock if lock is not None else threading.RLock()
        self.memory = bytearray(self.TABLE_SIZE)
        self._by_name = {reg.name: reg for reg in self.TABLE}
        self._owner: list[Register | None] = [None] * self.TABLE_SIZE
        for reg in self.TABLE:
            for a in range(reg.address, reg.address + reg.size):
                if self._owner[a] is not None:
                    raise ValueError(f"{type(self).__name__}: registers overlap at address {a}")
                self._owner[a] = reg
        self._registered: tuple[int, bytes] | None = None
        self.hardware_error = 0  # bits 0, 2, 5 reported in every status packet (set by the physics side)
        self._reset_memory(device_id)

    # ----------------------------------------------------------------- memory
    def _reset_memory(self, device_id: int) -> None:
        with self.lock:
            self.memory[:] = bytes(self.TABLE_SIZE)
            for reg in self.TABLE:
                self._put(reg, reg.initial)
            self._put(self._by_name["id"], device_id)
            self._registered = None

    def _put(self, reg: Register, value: int) -> None:
        self.memory[reg.address : reg.address + reg.size] = int(value).to_bytes(reg.size, "little", signed=reg.signed)

    def _get(self, reg: Register, memory: bytes | bytearray | None = None) -> int:
        mem = self.memory if memory is None else memory
        return int.from_bytes(mem[reg.address : reg.address + reg.size], "little", signed=reg.signed)

    def register(self, name: str) -> Register:
        """The register called ``name`` (KeyError names the known ones)."""
        try:
            return self._by_name[name]
        except KeyError:
            raise KeyError(f"{type(self).__name__} has no register {name!r}; known: {sorted(self._by_name)}") from None

    def get(self, name: str) -> int:
        """Value of a register by name (as the host would read it)."""
        with self.lock:
            return self._get(self.register(name))

    def set(self, name: str, value: int) -> None:
        """Set a register by name from the device side (no access rules: this is the firmware)."""
        with self.lock:
            self._put(self.register(name), value)

    @property
    def id(self) -> int:
        with self.lock:
            return self.memory[self.ADDR_ID]

    @property
    def return_delay_s(self) -> float:
        """Return delay register (2 us units) in seconds."""
        with self.lock:
            return 2e-6 * self.memory[self.ADDR_RETURN_DELAY]

    @property
    def baud(self) -> float:
        """Baud rate the device listens at [bit/s], from its baud register."""
        with self.lock:
            return baud_from_code(self.memory[self.ADDR_BAUD])

    @property
    def status_return_level(self) -> int:
        with self.lock:
            return self.memory[self.ADDR_STATUS_RETURN_LEVEL]

    # ----------------------------------------------------------- instructions
    def answers(self, instruction: int) -> bool:
        """Whether the status return level lets this instruction get a status packet."""
        level = self.status_return_level
        if instruction == p.PING:
            return True
        if instruction == p.READ:
            return level >= 1
        return level >= 2

    def handle(self, instruction: int, params: bytes) -> tuple[int, bytes]:
        """Execute one instruction addressed to this device; return ``(error bits, reply params)``.

        Whether the answer is sent (broadcast, status return level) is the bus's decision.
        """
        with self.lock:
            if instruction == p.PING:
                return self._status(0), b""
            if instruction == p.READ:
                return self._read(params)
            if instruction == p.WRITE:
                return self._write(params, now=True)
            if instruction == p.REG_WRITE:
                return self._write(params, now=False)
            if instruction == p.ACTION:
                if self._registered is None:
                    return self._status(p.ERR_INSTRUCTION), b""
                address, data = self._registered
                self._registered = None
                self._on_registered(False)
                self._commit(address, data)
                return self._status(0), b""
            if instruction == p.FACTORY_RESET:
                self._reset_memory(self.FACTORY_ID)
                return self._status(0), b""
            return self._status(p.ERR_INSTRUCTION), b""

    def checksum_error(self) -> int:
        """Error byte for an instruction packet whose checksum was wrong."""
        with self.lock:
            return self._status(p.ERR_CHECKSUM)

    def _status(self, bits: int) -> int:
        return (bits | self.hardware_error) & 0x7F

    def _read(self, params: bytes) -> tuple[int, bytes]:
        if len(params) != 2:
            return self._status(p.ERR_INSTRUCTION), b""
        address, length = params
        if length == 0 or address + length > self.TABLE_SIZE:
            return self._status(p.ERR_RANGE), b""
        data = bytes(self.memory[address : address + length])
        self._after_read(address, length)
        return self._status(0), data

    def check_write(self, address: int, data: bytes) -> int:
        """Error bits a write of ``data`` at ``address`` would get (0: acceptable)."""
        with self.lock:
            if not data:
                return p.ERR_INSTRUCTION
            end = address + len(data)
            if end > self.TABLE_SIZE:
                return p.ERR_RANGE
            touched = []
            for a in range(address, end):
                reg = self._owner[a]
                if reg is None or not reg.writable:
                    return p.ERR_INSTRUCTION
                if reg.eeprom and self._eeprom_locked():
                    return p.ERR_INSTRUCTION
                if reg not in touched:
                    touched.append(reg)
            candidate = bytearray(self.memory)
            candidate[address:end] = data
            bits = 0
            for reg in touched:
                value = self._get(reg, candidate)
                if not reg.low <= value <= reg.max_value:
                    bits |= p.ERR_RANGE
            return bits | self._extra_write_check(candidate, touched)

    def _write(self, params: bytes, *, now: bool) -> tuple[int, bytes]:
        if len(params) < 2:
            return self._status(p.ERR_INSTRUCTION), b""
        address, data = params[0], bytes(params[1:])
        bits = self.check_write(address, data)
        if bits:
            return self._status(bits), b""
        if now:
            self._commit(address, data)
        else:
            self._registered = (address, data)
            self._on_registered(True)
        return self._status(0), b""

    def sync_write(self, address: int, data: bytes) -> None:
        """Apply this device's share of a SYNC_WRITE (never answered; refused writes are ignored)."""
        with self.lock:
            if not self.check_write(address, data):
                self._commit(address, data)

    def _commit(self, address: int, data: bytes) -> None:
        self.memory[address : address + len(data)] = data
        self._after_write(address, len(data))

    # ----------------------------------------------------- subclass hooks
    def _eeprom_locked(self) -> bool:
        return False

    def _extra_write_check(self, candidate: bytearray, touched: Sequence[Register]) -> int:
        return 0

    def _after_write(self, address: int, length: int) -> None:
        pass

    def _after_read(self, address: int, length: int) -> None:
        pass

    def _on_registered(self, pending: bool) -> None:
        pass

    def tick(self, now_us: int) -> None:
        """Advance device timers to ``now_us`` [us] (the physics side's clock)."""


def _r(name, address, size, access, initial=0, low=0, high=None, eeprom=False, signed=False):
    return Register(name, address, size, access, initial, low, high, eeprom, signed)


class AX12A(Device):
    """ROBOTIS AX-12A servo (model number 12) with its Protocol 1.0 control table.

    Position ticks 0-1023 over 0-300 degrees (512 = 150 degrees); speeds and loads as the
    registers encode them (bit 10 of present speed/load is the direction, set = CW).
    The physics side reads the commands (``torque_enabled``, ``goal_position`` ...) and writes
    the measured state with ``set_state``.
    """

    MODEL_NUMBER = ax.AX12A_MODEL_NUMBER
    FIRMWARE = 24
    TABLE_SIZE = 50
    FACTORY_ID = 1
    TABLE = (
        _r("model_number", ax.ADDR_MODEL_NUMBER, 2, "R", ax.AX12A_MODEL_NUMBER, eeprom=True),
        _r("firmware_version", 2, 1, "R", 24, eeprom=True),
        _r("id", ax.ADDR_ID, 1, "RW", 1, 0, 253, eeprom=True),
        _r("baud_rate", 4, 1, "RW", 1, 0, 254, eeprom=True),
        _r("return_delay", ax.ADDR_RETURN_DELAY, 1, "RW", 250, 0, 254, eeprom=True),
        _r("cw_angle_limit", ax.ADDR_CW_ANGLE_LIMIT, 2, "RW", 0, 0, ax.TICKS_MAX, eeprom=True),
        _r("ccw_angle_limit", ax.ADDR_CCW_ANGLE_LIMIT, 2, "RW", ax.TICKS_MAX, 0, ax.TICKS_MAX, eeprom=True),
        _r("temperature_limit", 11, 1, "RW", 70, 0, 150, eeprom=True),
        _r("min_voltage", 12, 1, "RW", 60, 50, 160, eeprom=True),
        _r("max_voltage", 13, 1, "RW", 140, 50, 160, eeprom=True),
        _r("max_torque", 14, 2, "RW", 1023, 0, 1023, eeprom=True),
        _r("status_return_level", ax.ADDR_STATUS_RETURN_LEVEL, 1, "RW", 2, 0, 2, eeprom=True),
        _r("alarm_led", 17, 1, "RW", 36, 0, 127, eeprom=True),
        _r("alarm_shutdown", 18, 1, "RW", 36, 0, 127, eeprom=True),
        _r("torque_enable", ax.ADDR_TORQUE_ENABLE, 1, "RW", 0, 0, 1),
        _r("led", 25, 1, "RW", 0, 0, 1),
        _r("cw_compliance_margin", ax.ADDR_CW_COMPLIANCE_MARGIN, 1, "RW", 1, 0, 255),
        _r("ccw_compliance_margin", ax.ADDR_CCW_COMPLIANCE_MARGIN, 1, "RW", 1, 0, 255),
        _r("cw_compliance_slope", ax.ADDR_CW_COMPLIANCE_SLOPE, 1, "RW", 32, 0, 254),
        _r("ccw_compliance_slope", ax.ADDR_CCW_COMPLIANCE_SLOPE, 1, "RW", 32, 0, 254),
        _r("goal_position", ax.ADDR_GOAL_POSITION, 2, "RW", 512, 0, ax.TICKS_MAX),
        _r("moving_speed", ax.ADDR_MOVING_SPEED, 2, "RW", 0, 0, 2047),
        _r("torque_limit", ax.ADDR_TORQUE_LIMIT, 2, "RW", 1023, 0, 1023),
        _r("present_position", ax.ADDR_PRESENT_POSITION, 2, "R", 512),
        _r("present_speed", ax.ADDR_PRESENT_SPEED, 2, "R", 0),
        _r("present_load", ax.ADDR_PRESENT_LOAD, 2, "R", 0),
        _r("present_voltage", 42, 1, "R", 120),
        _r("present_temperature", 43, 1, "R", 25),
        _r("registered", 44, 1, "R", 0),
        _r("moving", 46, 1, "R", 0),
        _r("lock", 47, 1, "RW", 0, 0, 1),
        _r("punch", 48, 2, "RW", 32, 0, 1023),
    )

    def __init__(self, device_id: int, *, lock: threading.RLock | None = None):
        super().__init__(device_id, lock=lock)

    def _eeprom_locked(self) -> bool:
        return self.memory[47] == 1

    def _extra_write_check(self, candidate: bytearray, touched: Sequence[Register]) -> int:
        goal = self._by_name["goal_position"]
        if goal not in touched:
            return 0
        cw = self._get(self._by_name["cw_angle_limit"], candidate)
        ccw = self._get(self._by_name["ccw_angle_limit"], candidate)
        if cw == 0 and ccw == 0:  # wheel mode: goal position unused
            return 0
        value = self._get(goal, candidate)
        return p.ERR_ANGLE_LIMIT if not cw <= value <= ccw else 0

    def _on_registered(self, pending: bool) -> None:
        self.memory[44] = 1 if pending else 0

    # ---------------------------------------------------- physics accessors
    def torque_enabled(self) -> bool:
        """Torque enable register (24) is 1."""
        return self.get("torque_enable") == 1

    def goal_position(self) -> int:
        """Goal position [ticks, 0-1023]."""
        return self.get("goal_position")

    def moving_speed(self) -> int:
        """Moving speed register (0.111 rpm a unit in joint mode; 0 = fastest, no speed control)."""
        return self.get("moving_speed")

    def compliance(self) -> tuple[int, int, int, int]:
        """``(cw_margin, ccw_margin, cw_slope, ccw_slope)`` in register units (ticks)."""
        with self.lock:
            return tuple(self.memory[ax.ADDR_CW_COMPLIANCE_MARGIN:ax.ADDR_CCW_COMPLIANCE_SLOPE + 1])

    def torque_limit(self) -> int:
        """Torque limit register (0-1023, 0.1 % of the maximum torque a unit)."""
        return self.get("torque_limit")

    def angle_limits(self) -> tuple[int, int]:
        """``(cw, ccw)`` angle limits [ticks]; both 0 is wheel mode."""
        with self.lock:
            return self.get("cw_angle_limit"), self.get("ccw_angle_limit")

    def set_state(self, position_ticks: int, speed: int, load: int) -> None:
        """Measured state from the physics side, in register encoding.

        ``position_ticks`` 0-1023; ``speed`` and ``load`` 0-2047 (magnitude 0-1023, bit 10 set =
        CW direction). Also sets the moving flag (46) from the speed magnitude.
        """
        checks = (("position_ticks", position_ticks, ax.TICKS_MAX), ("speed", speed, 2047), ("load", load, 2047))
        for name, value, high in checks:
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 0 <= value <= high:
                raise ValueError(f"AX12A {self.id}: {name} must be an integer in [0, {high}], got {value!r}")
        with self.lock:
            self.set("present_position", int(position_ticks))
            self.set("present_speed", int(speed))
            self.set("present_load", int(load))
            self.memory[46] = 1 if (int(speed) & 0x3FF) else 0


# ---------------------------------------------------------------------------- load-cell board
LC_MODEL_NUMBER = 0x7443  # 29763: the tdcr-twin load-cell board (see hardware/PROTOCOL.md)
LC_FIRMWARE = 1
LC_CELLS = 6
LC_SAMPLE_ADDRESS = 32
LC_SAMPLE_LENGTH = 46  # 32..77: sequence, timestamp, status, masks, tensions, raw counts
LC_TENSION_SCALE_N = 0.01  # N per tension register unit

LC_STATUS_STALE = 0x01
LC_STATUS_SATURATED = 0x02
LC_STATUS_OVER_LIMIT = 0x04
LC_STATUS_WATCHDOG = 0x08


class LoadCellBoardDevice(Device):
    """The six-channel load-cell board (default ID 100), as specified in ``hardware/PROTOCOL.md``.

    Physics side:

    - ``set_sample(timestamp_us, tensions_n (6,), raw_counts (6,), saturated (6,), over_limit (6,))``
      publishes a new conversion: the sequence number increments (wrapping at 2**16), the
      sample block registers and the status bits are updated;
    - the host's tare request (a write of a cell mask to address 24) is read with
      ``tare_requested() -> mask`` and acknowledged with ``clear_tare()`` once the physics side
      has zeroed those cells (the register reads back the pending mask until then);
    - ``tick(now_us)`` advances the board clock and runs the watchdog and the stale timer; the
      physics side calls it (typically right after ``set_sample``, with the same time base as
      the timestamps). Nothing else advances the clock: without ticks there is no watchdog or
      stale timeout. The stale timer counts from the last tick before the latest sample; a
      watchdog read is timed at the last tick before it;
    - fault switches: ``freeze`` (the sample block stops updating, no flag is raised),
      ``stale`` (the stale bit is forced on).
    """

    MODEL_NUMBER = LC_MODEL_NUMBER
    FIRMWARE = LC_FIRMWARE
    TABLE_SIZE = 78
    FACTORY_ID = 100
    TABLE = (
        _r("model_number", 0, 2, "R", LC_MODEL_NUMBER, eeprom=True),
        _r("firmware_version", 2, 1, "R", LC_FIRMWARE, eeprom=True),
        _r("id", 3, 1, "RW", 100, 0, 253, eeprom=True),
        _r("baud_rate", 4, 1, "RW", 1, 0, 254, eeprom=True),
        _r("return_delay", 5, 1, "RW", 250, 0, 254, eeprom=True),
        _r("status_return_level", 16, 1, "RW", 2, 0, 2, eeprom=True),
        _r("tare", 24, 1, "RW", 0, 0, 0x3F),
        _r("watchdog_ms", 26, 2, "RW", 0, 0, 60000),
        _r("stale_timeout_ms", 28, 1, "RW", 50, 1, 255),
        _r("over_limit_threshold", 30, 2, "RW", 2940, 0, 32767),
        _r("sequence", 32, 2, "R", 0),
        _r("timestamp_us", 34, 4, "R", 0),
        _r("status", 38, 1, "R", 0),
        _r("saturated_mask", 39, 1, "R", 0),
        _r("over_limit_mask", 40, 1, "R", 0),
        *(_r(f"tension_{i + 1}", 42 + 2 * i, 2, "R", 0, signed=True) for i in range(LC_CELLS)),
        *(_r(f"raw_{i + 1}", 54 + 4 * i, 4, "R", 0, signed=True) for i in range(LC_CELLS)),
    )

    def __init__(self, device_id: int = 100, *, lock: threading.RLock | None = None):
        self._freeze = False
        self._stale = False
        self._now_us: int | None = None
        self._last_block_read_us: int | None = None
        self._last_sample_us: int | None = None
        self._stale_timer = False
        super().__init__(device_id, lock=lock)

    # ------------------------------------------------------------- physics
    def set_sample(self, timestamp_us: int, tensions_n, raw_counts, saturated, over_limit) -> None:
        """Publish one conversion of the six cells.

        ``timestamp_us`` board time [us] (wraps at 2**32); ``tensions_n`` (6,) [N], stored in
        0.01 N units and clipped to the int16 range; ``raw_counts`` (6,) int32 ADC counts;
        ``saturated`` / ``over_limit`` (6,) bool per cell (over-limit is also set for a cell
        whose tension exceeds the over-limit threshold register). Ignored while ``freeze``.
        """
        tensions = np.asarray(tensions_n, dtype=float).reshape(-1)
        raw = np.asarray(raw_counts).reshape(-1)
        sat = np.asarray(saturated, dtype=bool).reshape(-1)
        over = np.asarray(over_limit, dtype=bool).reshape(-1)
        for name, arr in (("tensions_n", tensions), ("raw_counts", raw), ("saturated", sat), ("over_limit", over)):
            if arr.shape != (LC_CELLS,):
                raise ValueError(f"{name} must have shape (6,), got {arr.shape}")
        if not np.all(np.isfinite(tensions)):
            raise ValueError(f"tensions_n must be finite, got {tensions}")
        if not np.issubdtype(raw.dtype, np.integer) or np.any(np.abs(raw.astype(np.int64)) > 2**31 - 1):
            raise ValueError(f"raw_counts must be int32 integers, got {raw}")
        with self.lock:
            if self._freeze:
                return
            units = np.clip(np.round(tensions / LC_TENSION_SCALE_N), -32768, 32767).astype(int)
            threshold = self.get("over_limit_threshold") * 10  # 0.1 N -> 0.01 N units
            over = over | (units > threshold)
            self.set("sequence", (self.get("sequence") + 1) & 0xFFFF)
            self.set("timestamp_us", int(timestamp_us) & 0xFFFFFFFF)
            for i in range(LC_CELLS):
                self.set(f"tension_{i + 1}", int(units[i]))
                self.set(f"raw_{i + 1}", int(raw[i]))
            self.memory[39] = int(sum(1 << i for i in range(LC_CELLS) if sat[i]))
            self.memory[40] = int(sum(1 << i for i in range(LC_CELLS) if over[i]))
            self._last_sample_us = self._now_us
            self._stale_timer = False
            self._update_status()

    def tare_requested(self) -> int:
        """Mask of the cells the host asked to tare (bit i = cell i + 1); 0 when none is pending."""
        return self.get("tare")

    def clear_tare(self) -> None:
        """Acknowledge the pending tare (the register reads 0 again)."""
        self.set("tare", 0)

    def tick(self, now_us: int) -> None:
        """Advance the board clock to ``now_us`` [us] and run the watchdog and stale timers.

        A clock that goes back (a twin reset) restarts both timers.
        """
        with self.lock:
            now_us = int(now_us)
            if self._now_us is not None and now_us < self._now_us:
                self._last_block_read_us = self._last_sample_us = None
            self._now_us = now_us
            if self._freeze:
                return
            if self._last_block_read_us is None:
                self._last_block_read_us = now_us
            if self._last_sample_us is None:
                self._last_sample_us = now_us
            watchdog_ms = self.get("watchdog_ms")
            if watchdog_ms and self._now_us - self._last_block_read_us > 1000 * watchdog_ms:
                self.memory[38] |= LC_STATUS_WATCHDOG
            if self._now_us - self._last_sample_us > 1000 * self.get("stale_timeout_ms"):
                self._stale_timer = True
            self._update_status()

    def _update_status(self) -> None:
        status = self.memory[38] & LC_STATUS_WATCHDOG
        if self._stale or self._stale_timer:
            status |= LC_STATUS_STALE
        if self.memory[39]:
            status |= LC_STATUS_SATURATED
        if self.memory[40]:
            status |= LC_STATUS_OVER_LIMIT
        self.memory[38] = status

    def _after_read(self, address: int, length: int) -> None:
        # a read that includes the sequence number feeds the watchdog; a latched watchdog bit
        # has now been reported once and is cleared
        if address <= LC_SAMPLE_ADDRESS < address + length:
            self._last_block_read_us = self._now_us
            if not self._freeze:
                self.memory[38] &= ~LC_STATUS_WATCHDOG & 0xFF

    def _after_write(self, address: int, length: int) -> None:
        if address <= 26 < address + length or address <= 27 < address + length:
            self._last_block_read_us = self._now_us
            self.memory[38] &= ~LC_STATUS_WATCHDOG & 0xFF

    @property
    def freeze(self) -> bool:
        """Fault switch: the firmware's sampling is hung; the sample block and sequence stop, no flag."""
        return self._freeze

    @freeze.setter
    def freeze(self, on: bool) -> None:
        with self.lock:
            self._freeze = bool(on)

    @property
    def stale(self) -> bool:
        """Fault switch: the stale status bit is forced on (the data keeps updating)."""
        return self._stale

    @stale.setter
    def stale(self, on: bool) -> None:
        with self.lock:
            self._stale = bool(on)
            if not self._freeze:
                self._update_status()
