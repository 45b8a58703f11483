"""The emulated half-duplex Dynamixel bus behind a pseudo-terminal.

``EmulatedBus(devices, lock=lock).start()`` returns a path such as ``/dev/pts/5`` that
``dynamixel_sdk.PortHandler`` opens as it would a USB adapter. A reader thread parses the
instruction packets (``hardware.bus.protocol.PacketParser``) and answers as the devices would:

- a unicast instruction to a known ID gets the device's status packet (error bits included),
  unless the device's status return level withholds it;
- broadcast (0xFE) instructions, SYNC_WRITE included, are executed by every device and never
  answered; unknown IDs are silent; a device whose baud register does not match the line's
  baud cannot decode the line and is silent too;
- a packet with a bad checksum addressed to a known device gets a status packet with the
  checksum bit (4) and nothing is executed;
- before answering, the bus waits the device's return delay (register 5, 2 us units) plus the
  wire time of the instruction and of the answer at the line's baud (10 bits a byte); the
  sleep overshoots by the scheduler's granularity (tens of us);
- a partial packet followed by 20 ms of silence is dropped (the devices' inter-byte timeout).

Fault injection, changeable while running, drawn from a seeded ``numpy.random.Generator``:
``drop_rate`` (the device executes but the answer is lost), ``corrupt_rate`` (one bit of
one parameter or checksum byte of the answer is flipped, so the host gets a complete packet
whose checksum fails; header, ID, LEN and error byte are left intact) and ``latency_s``
(every answer that late on top of the above [wall s], as a USB adapter's latency timer:
the host's cycles slow down; beyond its packet timeout, 34 ms in the SDK, answers are lost).
"""

from __future__ import annotations

import os
import select
import termios
import threading
import time
import tty
from dataclasses import dataclass

import numpy as np

from hardware.bus import protocol as p
from hardware.emulator.devices import Device

INTER_BYTE_TIMEOUT_S = 0.020
_POLL_S = 0.02


@dataclass
class BusCounters:
    """Counts since ``start`` (a snapshot: ``EmulatedBus.counters()`` returns a copy)."""

    received: int = 0  # complete frames parsed, good or bad checksum
    answered: int = 0  # status packets written to the host
    dropped: int = 0  # answers withheld by the drop_rate fault (or a full pty buffer)
    corrupted: int = 0  # answers sent with a flipped bit (corrupt_rate)
    checksum_errors: int = 0  # received frames whose checksum failed
    broadcasts: int = 0  # frames to 0xFE
    unknown_id: int = 0  # frames to an ID no device has
    garbage_bytes: int = 0  # bytes outside any frame


class EmulatedBus:
    """Devices on a pseudo-terminal, answering Protocol 1.0 instructions.

    ``devices`` maps each ID to its device (the key must equal the device's ID register);
    ``lock`` is the RLock shared with the devices and the physics thread; ``baud`` the line's
    baud [bit/s] used for the wire time; ``seed`` seeds the fault-injection generator.
    """

    def __init__(self, devices: dict[int, Device], *, lock: threading.RLock, baud: int = 1_000_000, seed: int = 0):
        if not devices:
            raise ValueError("EmulatedBus needs at least one device")
        for key, device in devices.items():
            if not isinstance(device, Device):
                raise ValueError(f"devices[{key}] is a {type(device).__name__}, not a hardware.emulator Device")
            if device.id != key:
                raise ValueError(f"devices[{key}] has ID register {device.id}; the key must equal the device ID")
        if lock is None or not hasattr(lock, "acquire"):
            raise ValueError("lock must be the threading.RLock shared with the devices")
        if not (isinstance(baud, (int, float)) and baud > 0):
            raise ValueError(f"baud must be a positive number of bit/s, got {baud!r}")
        self.devices = dict(devices)
        self.lock = lock
        self.baud = float(baud)
        self._rng = np.random.default_rng(seed)
        self._drop_rate = 0.0
        self._corrupt_rate = 0.0
        self._latency_s = 0.0
        self.on_ping = None  # on_ping(device_id): called when a PING to a known ID arrives
        self._counters = BusCounters()
        self._counter_lock = threading.Lock()
        self._parser = p.PacketParser()
        self._master: int | None = None
        self._slave: int | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.path: str | None = None

    # ------------------------------------------------------------ switches
    @property
    def drop_rate(self) -> float:
        """Probability [0, 1] that an answer is withheld."""
        return self._drop_rate

    @drop_rate.setter
    def drop_rate(self, rate: float) -> None:
        self._drop_rate = self._check_rate("drop_rate", rate)

    @property
    def corrupt_rate(self) -> float:
        """Probability [0, 1] that an answer is sent with one bit flipped."""
        return self._corrupt_rate

    @corrupt_rate.setter
    def corrupt_rate(self, rate: float) -> None:
        self._corrupt_rate = self._check_rate("corrupt_rate", rate)

    @property
    def latency_s(self) -> float:
        """Extra delay of every answer [wall s] (module docstring)."""
        return self._latency_s

    @latency_s.setter
    def latency_s(self, seconds: float) -> None:
        seconds = float(seconds)
        if not 0.0 <= seconds < float("inf"):
            raise ValueError(f"latency_s must be a finite number >= 0, got {seconds}")
        self._latency_s = seconds

    @staticmethod
    def _check_rate(name: str, rate: float) -> float:
        rate = float(rate)
        if not 0.0 <= rate <= 1.0:
            raise ValueError(f"{name} must be in [0, 1], got {rate}")
        return rate

    def counters(self) -> BusCounters:
        """A copy of the counters."""
        with self._counter_lock:
            c = BusCounters(**vars(self._counters))
        c.garbage_bytes = self._parser.garbage_bytes
        return c

    def _count(self, name: str) -> None:
        with self._counter_lock:
            setattr(self._counters, name, getattr(self._counters, name) + 1)

    # ----------------------------------------------------------- lifecycle
    def start(self) -> str:
        """Open the pseudo-terminal and start answering; return the slave path (e.g. /dev/pts/5)."""
        if self._thread is not None:
            raise RuntimeError(f"EmulatedBus already running on {self.path}")
        master, slave = os.openpty()
        tty.setraw(slave)  # no byte translated, no echo
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self.path = os.ttyname(slave)
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"EmulatedBus {self.path}", daemon=True)
        self._thread.start()
        return self.path

    def stop(self) -> None:
        """Stop the reader thread and close the pseudo-terminal (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            if self._thread.is_alive():
                raise RuntimeError("EmulatedBus reader thread did not stop")
            self._thread = None
        for fd in (self._master, self._slave):
            if fd is not None:
                os.close(fd)
        self._master = self._slave = None

    def __enter__(self) -> EmulatedBus:
        if self._thread is None:
            self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def round_trip_s(self, packet: bytes, answer_bytes: int, *, tries: int = 10,
                     timeout_s: float = 0.05) -> float | None:
        """The median wall time [s] of ``tries`` transactions from the host's end of the
        pseudo-terminal (the slave this bus holds open): ``packet`` (an instruction) written,
        its ``answer_bytes``-byte status packet read back; the reader thread's parsing and
        answering, the device's return delay and the wire time included. None if no try was
        answered within ``timeout_s`` (a fault that withholds answers). For the emulator's
        start-up measurement, before a host opens the port: what the tries leave unread is
        flushed, so that the host's first PING finds the line empty."""
        if self._slave is None:
            raise RuntimeError("the bus is not running: call start() first")
        if not (isinstance(tries, int) and tries >= 1 and answer_bytes >= 1):
            raise ValueError(f"round_trip_s needs tries >= 1 and answer_bytes >= 1, got {tries!r}, {answer_bytes!r}")
        times = []
        try:
            for _ in range(tries):
                t0 = time.perf_counter()
                os.write(self._slave, packet)
                got = b""
                while len(got) < answer_bytes:
                    left = t0 + timeout_s - time.perf_counter()
                    if left <= 0 or not select.select([self._slave], [], [], left)[0]:
                        break
                    got += os.read(self._slave, answer_bytes - len(got))
                if len(got) == answer_bytes:
                    times.append(time.perf_counter() - t0)
        finally:
            termios.tcflush(self._slave, termios.TCIFLUSH)
        return float(np.median(times)) if times else None

    # ---------------------------------------------------------------- wire
    def _run(self) -> None:
        last_byte = time.monotonic()
        while not self._stop.is_set():
            try:
                readable, _, _ = select.select([self._master], [], [], _POLL_S)
            except (OSError, ValueError):
                return
            if not readable:
                if self._parser.pending and time.monotonic() - last_byte > INTER_BYTE_TIMEOUT_S:
                    self._parser.reset()
                continue
            try:
                data = os.read(self._master, 4096)
            except BlockingIOError:
                continue
            except OSError:  # EIO: no slave open (cannot happen while we hold it), or closed
                time.sleep(_POLL_S)
                continue
            now = time.monotonic()
            if self._parser.pending and now - last_byte > INTER_BYTE_TIMEOUT_S:
                self._parser.reset()
            last_byte = now
            for packet in self._parser.feed(data):
                self._serve(packet)

    def _listening(self, device: Device) -> bool:
        return abs(device.baud - self.baud) <= 0.03 * self.baud

    def _serve(self, packet: p.Packet) -> None:
        self._count("received")
        with self.lock:
            by_id = {d.id: d for d in self.devices.values() if self._listening(d)}
            if not packet.checksum_ok:
                self._count("checksum_errors")
                device = by_id.get(packet.device_id)
                if device is None:
                    return
                reply = p.status_packet(device.id, device.checksum_error())
                delay = device.return_delay_s
            elif packet.device_id == p.BROADCAST_ID:
                self._count("broadcasts")
                self._broadcast(packet, by_id)
                return
            else:
                device = by_id.get(packet.device_id)
                if device is None:
                    self._count("unknown_id")
                    return
                if packet.code == p.PING and self.on_ping is not None:
                    self.on_ping(packet.device_id)
                answers = device.answers(packet.code)  # the level in force when the packet arrived
                error, params = device.handle(packet.code, packet.params)
                if not answers:
                    return
                reply = p.status_packet(packet.device_id, error, params)  # a new ID applies after the answer
                delay = device.return_delay_s
        self._answer(packet, reply, delay)

    def _broadcast(self, packet: p.Packet, by_id: dict[int, Device]) -> None:
        if packet.code == p.SYNC_WRITE:
            try:
                address, _, blocks = p.parse_sync_write(packet.params)
            except ValueError:
                return
            for device_id, data in blocks.items():
                if device_id in by_id:
                    by_id[device_id].sync_write(address, data)
        elif packet.code in (p.WRITE, p.REG_WRITE, p.ACTION, p.FACTORY_RESET):
            for device in by_id.values():
                device.handle(packet.code, packet.params)

    def _answer(self, packet: p.Packet, reply: bytes, delay_s: float) -> None:
        if self._drop_rate and self._rng.random() < self._drop_rate:
            self._count("dropped")
            return
        if self._corrupt_rate and self._rng.random() < self._corrupt_rate:
            buf = bytearray(reply)
            index = int(self._rng.integers(5, len(buf)))  # a parameter or the checksum
            buf[index] ^= 1 << int(self._rng.integers(0, 8))
            reply = bytes(buf)
            self._count("corrupted")
        wire_s = 10.0 * (len(packet.raw) + len(reply)) / self.baud
        time.sleep(delay_s + wire_s + self._latency_s)
        try:
            os.write(self._master, reply)
        except (BlockingIOError, OSError):
            self._count("dropped")
            return
        self._count("answered")
