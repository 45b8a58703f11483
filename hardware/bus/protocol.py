"""Dynamixel Protocol 1.0 packets in plain Python: building, checksums and incremental parsing.

The robot-side client talks through the official ``dynamixel_sdk``; this module is the other
side of the wire (the emulator) and the byte-exact reference for the tests.

Frame (instruction and status alike)::

    FF FF ID LEN CODE P1 .. PN CHK      LEN = N + 2
    CHK = ~(ID + LEN + CODE + P1 + .. + PN) & 0xFF

CODE is the instruction in an instruction packet and the error byte in a status packet.
Multi-byte register values are little-endian. ID 0xFE is broadcast: every device executes the
instruction and none answers.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

HEADER = b"\xff\xff"
BROADCAST_ID = 0xFE
MAX_DEVICE_ID = 0xFD  # IDs 0-253 address one device; 0xFE is broadcast, 0xFF cannot follow the header
MAX_PACKET_BYTES = 250  # the SDK's TX/RX packet buffers; a frame longer than this is impossible here
MIN_LENGTH = 2  # LEN of a packet without parameters (CODE + CHK)
MAX_LENGTH = MAX_PACKET_BYTES - 4  # LEN counts everything after itself

# Instructions
PING = 0x01
READ = 0x02
WRITE = 0x03
REG_WRITE = 0x04
ACTION = 0x05
FACTORY_RESET = 0x06
SYNC_WRITE = 0x83
BULK_READ = 0x92  # listed for decoding only: AX servos do not implement it reliably

INSTRUCTION_NAMES = {
    PING: "PING",
    READ: "READ",
    WRITE: "WRITE",
    REG_WRITE: "REG_WRITE",
    ACTION: "ACTION",
    FACTORY_RESET: "FACTORY_RESET",
    SYNC_WRITE: "SYNC_WRITE",
    BULK_READ: "BULK_READ",
}

# Error byte of a status packet
ERR_INPUT_VOLTAGE = 0x01  # bit 0
ERR_ANGLE_LIMIT = 0x02  # bit 1: goal position outside the CW/CCW angle limits
ERR_OVERHEATING = 0x04  # bit 2
ERR_RANGE = 0x08  # bit 3: a value (or address span) out of range
ERR_CHECKSUM = 0x10  # bit 4: the instruction packet's checksum was wrong
ERR_OVERLOAD = 0x20  # bit 5
ERR_INSTRUCTION = 0x40  # bit 6: unknown instruction, write to a read-only address, ACTION without REG_WRITE

ERROR_BIT_NAMES = {
    ERR_INPUT_VOLTAGE: "input_voltage",
    ERR_ANGLE_LIMIT: "angle_limit",
    ERR_OVERHEATING: "overheating",
    ERR_RANGE: "range",
    ERR_CHECKSUM: "checksum",
    ERR_OVERLOAD: "overload",
    ERR_INSTRUCTION: "instruction",
}


def error_names(error: int) -> list[str]:
    """Names of the bits set in a status packet's error byte, lowest bit first."""
    return [name for bit, name in ERROR_BIT_NAMES.items() if error & bit]


def checksum(body: Iterable[int]) -> int:
    """Protocol 1.0 checksum of ID, LEN, CODE and parameters (everything between header and CHK).

    ``checksum(b"\\x01\\x02\\x01") == 0xFB`` (PING of ID 1).
    """
    return ~sum(body) & 0xFF


def _check_byte(name: str, value: int, low: int = 0, high: int = 0xFF) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ValueError(f"{name} must be an integer in [{low}, {high}], got {value!r}")
    return value


def _frame(device_id: int, code: int, params: bytes) -> bytes:
    length = len(params) + 2
    if length > MAX_LENGTH:
        raise ValueError(
            f"packet of {len(params)} parameter bytes is longer than {MAX_PACKET_BYTES} bytes in all"
        )
    body = bytes((device_id, length, code)) + params
    return HEADER + body + bytes((checksum(body),))


def instruction_packet(device_id: int, instruction: int, params: bytes | Iterable[int] = b"") -> bytes:
    """Instruction packet ``FF FF ID LEN INST P.. CHK``.

    ``device_id`` 0-253 or 0xFE (broadcast); ``params`` bytes (each 0-255).
    ``instruction_packet(1, PING) == bytes.fromhex("FFFF010201FB")``.
    """
    _check_byte("device_id", device_id, 0, BROADCAST_ID)
    _check_byte("instruction", instruction)
    return _frame(device_id, instruction, bytes(params))


def status_packet(device_id: int, error: int = 0, params: bytes | Iterable[int] = b"") -> bytes:
    """Status packet ``FF FF ID LEN ERR P.. CHK`` as a device answers.

    ``device_id`` 0-253 (broadcast never answers); ``error`` 0-0x7F (bit 7 is unused).
    """
    _check_byte("device_id", device_id, 0, MAX_DEVICE_ID)
    _check_byte("error", error, 0, 0x7F)
    return _frame(device_id, error, bytes(params))


def ping_packet(device_id: int) -> bytes:
    """PING of one device."""
    return instruction_packet(device_id, PING)


def read_packet(device_id: int, address: int, length: int) -> bytes:
    """READ of ``length`` bytes (1-255) from ``address`` (0-255)."""
    _check_byte("address", address)
    _check_byte("length", length, 1, 0xFF)
    return instruction_packet(device_id, READ, (address, length))


def write_packet(device_id: int, address: int, data: bytes | Iterable[int]) -> bytes:
    """WRITE of ``data`` (at least one byte) starting at ``address``."""
    _check_byte("address", address)
    data = bytes(data)
    if not data:
        raise ValueError("write_packet needs at least one data byte")
    return instruction_packet(device_id, WRITE, bytes((address,)) + data)


def sync_write_packet(address: int, length: int, data: Mapping[int, bytes | Iterable[int]]) -> bytes:
    """SYNC_WRITE to the broadcast ID: ``length`` bytes at ``address`` on every device in ``data``.

    Parameters are ``address, length`` then ``ID, length bytes`` per device, in the mapping's
    order; LEN = (length + 1) * N + 4. Every device's data must be exactly ``length`` bytes.
    """
    _check_byte("address", address)
    _check_byte("length", length, 1, 0xFF)
    if not data:
        raise ValueError("sync_write_packet needs at least one device")
    params = bytearray((address, length))
    for device_id, payload in data.items():
        _check_byte("device id", device_id, 0, MAX_DEVICE_ID)
        payload = bytes(payload)
        if len(payload) != length:
            raise ValueError(f"device {device_id}: {len(payload)} data bytes, the SYNC_WRITE declares {length}")
        params.append(device_id)
        params += payload
    return instruction_packet(BROADCAST_ID, SYNC_WRITE, bytes(params))


def parse_sync_write(params: bytes) -> tuple[int, int, dict[int, bytes]]:
    """Split SYNC_WRITE parameters into ``(address, length, {id: data})``.

    Raises ValueError when the parameter count does not match the declared data length.
    """
    if len(params) < 2:
        raise ValueError("SYNC_WRITE needs at least address and length")
    address, length = params[0], params[1]
    rest = params[2:]
    if length == 0 or len(rest) == 0 or len(rest) % (length + 1):
        raise ValueError(f"SYNC_WRITE of {len(rest)} bytes does not split into (id + {length} bytes) blocks")
    blocks = {}
    for i in range(0, len(rest), length + 1):
        blocks[rest[i]] = bytes(rest[i + 1 : i + 1 + length])
    return address, length, blocks


@dataclass(frozen=True)
class Packet:
    """One frame off the wire.

    ``code`` is the instruction (instruction packet) or the error byte (status packet): the
    framing is the same, the direction tells which. ``checksum_ok`` is False for a frame whose
    checksum did not match; such a frame is still reported (with ``received_checksum``) so that
    a device can answer with the checksum error bit.
    """

    device_id: int
    code: int
    params: bytes
    raw: bytes
    checksum_ok: bool = True

    @property
    def received_checksum(self) -> int:
        return self.raw[-1]

    @property
    def expected_checksum(self) -> int:
        return checksum(self.raw[2:-1])


class PacketParser:
    """Incremental Protocol 1.0 frame parser: ``feed(bytes) -> [Packet, ...]``.

    - Bytes before a header ``FF FF`` are skipped and counted in ``garbage_bytes``.
    - A header followed by an impossible ID (0xFF) or an impossible LEN (< 2 or > ``max_length``)
      is not a frame: its first byte is dropped and the search goes on (``length_errors`` counts
      the impossible lengths), so a stray ``FF FF`` inside garbage cannot swallow the next frame.
    - A frame with a wrong checksum is returned with ``checksum_ok=False`` and counted in
      ``checksum_failures``; its declared span is consumed.
    - A frame split across ``feed`` calls is completed by later calls; ``pending`` is the number
      of buffered bytes and ``reset()`` drops them (a device's inter-byte timeout).
    """

    def __init__(self, *, max_length: int = MAX_LENGTH):
        if not MIN_LENGTH <= max_length <= 0xFF:
            raise ValueError(f"max_length must be in [{MIN_LENGTH}, 255], got {max_length}")
        self.max_length = max_length
        self._buffer = bytearray()
        self.packets = 0
        self.garbage_bytes = 0
        self.length_errors = 0
        self.checksum_failures = 0

    @property
    def pending(self) -> int:
        """Bytes buffered towards an incomplete frame."""
        return len(self._buffer)

    def reset(self) -> None:
        """Drop any partial frame (counted as garbage)."""
        self.garbage_bytes += len(self._buffer)
        self._buffer.clear()

    def feed(self, data: bytes) -> list[Packet]:
        """Add received bytes; return the frames completed by them, in wire order."""
        buf = self._buffer
        buf += data
        out: list[Packet] = []
        while True:
            start = buf.find(HEADER)
            if start < 0:
                # keep a trailing 0xFF: it may be the first header byte
                keep = 1 if buf.endswith(b"\xff") else 0
                self.garbage_bytes += len(buf) - keep
                del buf[: len(buf) - keep]
                break
            if start:
                self.garbage_bytes += start
                del buf[:start]
            if len(buf) < 4:
                break
            device_id, length = buf[2], buf[3]
            if device_id == 0xFF:  # FF FF FF: the first FF is garbage
                self.garbage_bytes += 1
                del buf[0]
                continue
            if not MIN_LENGTH <= length <= self.max_length:
                self.length_errors += 1
                self.garbage_bytes += 1
                del buf[0]
                continue
            total = length + 4
            if len(buf) < total:
                break
            raw = bytes(buf[:total])
            del buf[:total]
            ok = checksum(raw[2:-1]) == raw[-1]
            if not ok:
                self.checksum_failures += 1
            self.packets += 1
            out.append(Packet(device_id, raw[4], raw[5:-1], raw, ok))
        return out
