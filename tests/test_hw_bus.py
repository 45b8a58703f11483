"""The unmodified dynamixel_sdk client, ServoBus and LoadCellBoard against the emulated bus on a
real pseudo-terminal: six AX-12A servos and the load-cell board (ID 100).

Every deliberately unanswered request costs the SDK's reply timeout (about 34 ms at 1 Mbps),
so the tests keep those few."""

import json
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from dynamixel_sdk import COMM_RX_TIMEOUT, COMM_SUCCESS, PacketHandler, PortHandler, port_handler

from hardware import protocol as p
from hardware.emulator.bus import EmulatedBus
from hardware.emulator.devices import AX12A, LoadCellBoardDevice
from hardware.loadcells import MODEL_NUMBER, Calibration, LoadCellBoard, calibrate_main
from hardware.servos import BusError, ServoBus

SERVO_IDS = (1, 2, 3, 4, 5, 6)


class Rig:
    def __init__(self, seed=0):
        self.lock = threading.RLock()
        self.servos = {i: AX12A(i, lock=self.lock) for i in SERVO_IDS}
        self.board = LoadCellBoardDevice(100, lock=self.lock)
        self.emulator = EmulatedBus({**self.servos, 100: self.board}, lock=self.lock, seed=seed)
        self.path = self.emulator.start()


def wait_for(condition, timeout_s=10.0):
    """Poll ``condition`` until true (the emulator answers nothing to a broadcast to wait on);
    ``timeout_s`` only bounds a hang (the conditions here hold within milliseconds)."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "condition not met in time"
        time.sleep(0.001)


@pytest.fixture(autouse=True)
def patient_sdk(monkeypatch):
    """The SDK's reply timeout (the packet's transmit time + 2 x LATENCY_TIMER + 2 ms: 34 ms with
    a USB adapter's 16 ms latency timer) from a 100 ms timer, 202 ms. The emulated devices answer
    from a thread of this process, behind the test's thread (the SDK polls the port holding the
    GIL) and whatever else a loaded machine runs: with one core busy and other jobs beside, 34 ms
    was missed in 2 tests of one load-check round in three. No test here judges the timeout's
    length, only which requests time out (about 20 of them, which now take 3 s more)."""
    monkeypatch.setattr(port_handler, "LATENCY_TIMER", 100)


@pytest.fixture
def rig():
    rig = Rig()
    yield rig
    thread = rig.emulator._thread
    rig.emulator.stop()
    assert thread is not None and not thread.is_alive()


@pytest.fixture
def sdk(rig):
    port = PortHandler(rig.path)
    assert port.openPort()
    yield port, PacketHandler(1.0)
    port.closePort()


@pytest.fixture
def bus(rig):
    with ServoBus(rig.path, servo_ids=SERVO_IDS, error_threshold=4) as bus:
        yield bus


# ----------------------------------------------------------------- raw SDK
def test_sdk_pings_all_seven_devices_and_reads_and_writes(rig, sdk):
    port, ph = sdk
    for i in SERVO_IDS:
        assert ph.ping(port, i) == (12, COMM_SUCCESS, 0)
    assert ph.ping(port, 100) == (MODEL_NUMBER, COMM_SUCCESS, 0)
    assert ph.write2ByteTxRx(port, 3, 30, 600) == (COMM_SUCCESS, 0)
    assert ph.read2ByteTxRx(port, 3, 30) == (600, COMM_SUCCESS, 0)
    assert rig.servos[3].goal_position() == 600
    rig.servos[5].set_state(700, 0x400 | 20, 0x400 | 300)
    assert ph.read2ByteTxRx(port, 5, 36) == (700, COMM_SUCCESS, 0)
    assert ph.read2ByteTxRx(port, 5, 40) == (0x400 | 300, COMM_SUCCESS, 0)
    assert ph.read1ByteTxRx(port, 100, 3) == (100, COMM_SUCCESS, 0)
    assert ph.write2ByteTxRx(port, 100, 26, 250) == (COMM_SUCCESS, 0)
    assert rig.board.get("watchdog_ms") == 250


def test_broadcast_gets_no_reply(rig, sdk):
    port, ph = sdk
    before = rig.emulator.counters()
    assert ph.write1ByteTxOnly(port, p.BROADCAST_ID, 25, 1) == COMM_SUCCESS  # every LED on
    port.writePort(p.ping_packet(p.BROADCAST_ID))
    wait_for(lambda: rig.emulator.counters().received - before.received == 2)
    time.sleep(0.01)
    assert port.getBytesAvailable() == 0
    after = rig.emulator.counters()
    assert after.received - before.received == 2 and after.broadcasts - before.broadcasts == 2
    assert after.answered == before.answered
    assert all(s.get("led") == 1 for s in rig.servos.values())


def test_unknown_id_is_silent(rig, sdk):
    port, ph = sdk
    _, result, _ = ph.read1ByteTxRx(port, 42, 3)
    assert result == COMM_RX_TIMEOUT
    assert rig.emulator.counters().unknown_id == 1


def test_refused_writes_give_the_documented_error_bits(rig, sdk):
    port, ph = sdk
    assert ph.write2ByteTxRx(port, 1, 36, 100) == (COMM_SUCCESS, p.ERR_INSTRUCTION)  # present position: R
    assert rig.servos[1].get("present_position") == 512
    assert ph.write1ByteTxRx(port, 1, 24, 2) == (COMM_SUCCESS, p.ERR_RANGE)  # torque enable is 0/1
    assert ph.write2ByteTxRx(port, 100, 32, 7) == (COMM_SUCCESS, p.ERR_INSTRUCTION)  # board sequence: R
    assert ph.write1ByteTxRx(port, 100, 24, 0x40) == (COMM_SUCCESS, p.ERR_RANGE)  # tare mask is 6 bits
    assert ph.write2ByteTxRx(port, 2, 8, 600) == (COMM_SUCCESS, 0)  # CCW limit 600
    assert ph.write2ByteTxRx(port, 2, 30, 700) == (COMM_SUCCESS, p.ERR_ANGLE_LIMIT)
    assert rig.servos[2].goal_position() == 512


def test_bad_checksum_gets_the_checksum_bit(rig, sdk):
    port, ph = sdk
    bad = bytearray(p.write_packet(4, 25, b"\x01"))
    bad[-1] ^= 0xFF
    port.clearPort()
    port.writePort(bytes(bad))
    port.setPacketTimeout(6)
    reply, result = ph.rxPacket(port)
    assert result == COMM_SUCCESS and reply[2] == 4 and reply[4] == p.ERR_CHECKSUM
    assert rig.servos[4].get("led") == 0  # not executed
    assert rig.emulator.counters().checksum_errors == 1


def test_reg_write_waits_for_action(rig, sdk):
    port, ph = sdk
    assert ph.regWriteTxRx(port, 6, 30, 2, [0x20, 0x03]) == (COMM_SUCCESS, 0)
    assert rig.servos[6].goal_position() == 512 and rig.servos[6].get("registered") == 1
    ph.action(port, p.BROADCAST_ID)
    wait_for(lambda: rig.servos[6].goal_position() == 800)
    assert rig.servos[6].goal_position() == 800 and rig.servos[6].get("registered") == 0


def test_status_return_level_zero_answers_ping_only(rig, sdk):
    port, ph = sdk
    assert ph.write1ByteTxRx(port, 2, 16, 0) == (COMM_SUCCESS, 0)
    # the SDK's ping reads the model number after the PING: that READ goes unanswered
    _, result, _ = ph.read1ByteTxRx(port, 2, 3)
    assert result == COMM_RX_TIMEOUT
    port.clearPort()
    port.writePort(p.ping_packet(2))
    port.setPacketTimeout(6)
    assert ph.rxPacket(port)[1] == COMM_SUCCESS


# ---------------------------------------------------------------- ServoBus
def test_servo_bus_pings_configures_and_writes_goals(rig, bus):
    assert bus.ping_all() == {i: 12 for i in SERVO_IDS}
    bus.configure(angle_limits={i: (100 + i, 900 - i) for i in SERVO_IDS}, torque_limit=800, moving_speed=200)
    for i, servo in rig.servos.items():
        assert servo.angle_limits() == (100 + i, 900 - i)
        assert servo.torque_limit() == 800 and servo.moving_speed() == 200
        assert servo.get("return_delay") == 0 and servo.compliance() == (1, 1, 32, 32)
    bus.torque(True)
    assert all(s.torque_enabled() for s in rig.servos.values())
    goals = np.array([300, 400, 500, 600, 700, 800])
    bus.write_goals(goals)
    wait_for(lambda: rig.servos[6].goal_position() == 800)  # broadcast: no status packet to wait for
    assert [rig.servos[i].goal_position() for i in SERVO_IDS] == goals.tolist()


@pytest.mark.parametrize(
    "goals, message",
    [
        ([300, 400, 500, 600, 700, 899], "servo 6"),  # CCW limit of servo 6 is 894
        ([300, 400, 500.5, 600, 700, 800], "servo 3"),
        ([300, np.nan, 500, 600, 700, 800], "servo 2"),
        ([50, 400, 500, 600, 700, 800], "servo 1"),
        ([300, 400, 500], "shape"),
    ],
)
def test_write_goals_refuses_bad_ticks(rig, bus, goals, message):
    bus.configure(angle_limits={i: (100 + i, 900 - i) for i in SERVO_IDS})
    with pytest.raises(ValueError, match=message):
        bus.write_goals(goals)
    time.sleep(0.005)
    assert all(s.goal_position() == 512 for s in rig.servos.values())


def test_read_positions_and_signed_loads(rig, bus):
    for i, servo in rig.servos.items():
        servo.set_state(100 * i, 0, (0x400 if i % 2 else 0) | 10 * i)
    np.testing.assert_array_equal(bus.read_positions(), [100, 200, 300, 400, 500, 600])
    np.testing.assert_array_equal(bus.read_loads(), [-10, 20, -30, 40, -50, 60])


def test_generic_read_write_and_refusal(rig, bus):
    assert bus.write(3, 25, 1, 1)
    assert bus.read(3, 25, 1) == 1
    with pytest.raises(BusError, match="device 1 refused .* address 36") as info:
        bus.write(1, 36, 2, 5)
    assert info.value.device_id == 1 and info.value.address == 36 and info.value.failures == ["instruction"]
    assert bus.error_counts["instruction"] == 1


def test_corrupted_replies_are_counted_and_retried(rig, bus):
    rig.servos[2].set_state(321, 0, 0)
    rig.emulator.corrupt_rate = 0.3
    bus.error_threshold = 20
    values = [bus.read(2, 36, 2) for _ in range(30)]
    corrupted = rig.emulator.counters().corrupted
    assert corrupted > 0
    assert bus.error_counts["corrupt"] == corrupted
    assert all(v in (321, None) for v in values)
    # a read fails only when both its attempts were corrupted
    assert values.count(321) >= 30 - corrupted // 2
    assert 60 >= rig.emulator.counters().answered >= 30 + corrupted // 2


def test_a_reply_of_the_wrong_length_is_refused_and_retried(rig, bus, monkeypatch):
    """The SDK matches a status packet to its request by ID only: a late answer to an earlier
    WRITE of the same servo (no parameters) passes as the answer to a READ. Its length gives
    it away; it is counted as corrupt and the read is tried again, never decoded."""
    rig.servos[2].set_state(321, 0, 0)
    real = bus.packet_handler.readTxRx
    calls = []

    def late_write_status_first(port, dxl_id, address, length):
        calls.append(length)
        if len(calls) == 1:
            return [], 0, 0  # COMM_SUCCESS with the write's empty parameter list
        return real(port, dxl_id, address, length)

    monkeypatch.setattr(bus.packet_handler, "readTxRx", late_write_status_first)
    assert bus.read(2, 36, 2) == 321
    assert len(calls) == 2 and bus.error_counts["corrupt"] == 1


def test_dropped_replies_are_timeouts_and_past_the_threshold_raise(rig, bus):
    bus.error_threshold = 2
    rig.emulator.drop_rate = 1.0
    assert bus.read(4, 36, 2) is None  # two timeouts: at the threshold, not past it
    assert bus.error_counts["timeout"] == 2
    with pytest.raises(BusError, match=r"device 4 address 36: 3 consecutive failures \(timeout x3\)") as info:
        bus.read(4, 36, 2)
    assert info.value.failures == ["timeout"] * 3
    assert rig.emulator.counters().dropped == 3
    rig.emulator.drop_rate = 0.0
    assert bus.read(4, 36, 2) == 512 and bus.consecutive_failures == 0


def test_one_dead_servo_among_live_ones_raises(rig, bus):
    """The others' successes must not hide a servo that never answers."""
    bus.error_threshold = 3
    rig.servos[3].set("baud_rate", 34)  # servo 3 now listens at 57600 bit/s: deaf on this line
    with pytest.raises(BusError, match="device 3") as info:
        for _ in range(5):
            bus.read_positions()
    assert info.value.device_id == 3 and set(info.value.failures) == {"timeout"}


def test_torque_off_all_while_replies_are_dropped(rig, bus):
    bus.torque(True)
    assert all(s.torque_enabled() for s in rig.servos.values())
    rig.emulator.drop_rate = 0.3
    verified = bus.torque_off_all(raise_on_failure=False)
    assert all(s.get("torque_enable") == 0 for s in rig.servos.values())
    assert set(verified) == set(SERVO_IDS)
    assert rig.emulator.counters().dropped > 0


def test_torque_off_all_tries_every_servo_before_raising(rig, bus):
    for servo in rig.servos.values():
        servo.set("torque_enable", 1)
    rig.servos[1].set("baud_rate", 3)  # servo 1 listens at 500 kbps: deaf to the bus
    with pytest.raises(BusError, match=r"servos \[1\]"):
        bus.torque_off_all(attempts=1)
    assert [s.get("torque_enable") for s in rig.servos.values()] == [1, 0, 0, 0, 0, 0]


# ---------------------------------------------------------------- load cells
def test_board_sample_block_reads_back_set_sample(rig, bus):
    board = LoadCellBoard(bus)
    assert board.model_number() == MODEL_NUMBER and board.firmware_version() == 1
    tensions = [12.34, 0.0, -0.5, 100.0, 250.01, 3.3]
    raw = [123456, -7, 0, 2_000_000, -2_000_000, 42]
    saturated = [False, False, False, True, False, False]
    over = [False, False, False, False, True, False]
    rig.board.set_sample(987_654_321, tensions, raw, saturated, over)
    t0 = time.monotonic()
    sample = board.read()
    assert sample.sequence == 1 and sample.timestamp_us == 987_654_321
    np.testing.assert_allclose(sample.tensions_n, tensions, atol=1e-9)
    np.testing.assert_array_equal(sample.raw_counts, raw)
    np.testing.assert_array_equal(sample.saturated_cells, saturated)
    np.testing.assert_array_equal(sample.over_limit_cells, over)
    assert sample.saturated and sample.over_limit and not sample.stale and not sample.watchdog
    assert t0 <= sample.host_time_s <= time.monotonic()
    # the wire: one READ of 46 bytes at 32; tension 1 = 1234 = D2 04 at offset 10 of the block
    data = bus.read_bytes(100, 32, 46)
    assert data[10:12] == bytes.fromhex("D2 04") and data[22:26] == (123456).to_bytes(4, "little")
    rig.board.set_sample(1, [1.0] * 6, [0] * 6, [False] * 6, [False] * 6)
    second = board.read()
    assert second.sequence == 2 and not second.saturated and not second.over_limit


def test_over_limit_threshold_register(rig, bus):
    board = LoadCellBoard(bus)
    assert bus.write(100, 30, 2, 500)  # 50.0 N
    rig.board.set_sample(0, [49.9, 50.1, 0, 0, 0, 0], [0] * 6, [False] * 6, [False] * 6)
    sample = board.read()
    assert sample.over_limit and sample.over_limit_cells.tolist() == [False, True, False, False, False, False]


def test_freeze_stops_the_sequence_without_a_flag(rig, bus):
    board = LoadCellBoard(bus)
    dev = rig.board
    dev.tick(0)
    dev.set_sample(10, [1.0] * 6, [5] * 6, [False] * 6, [False] * 6)
    dev.freeze = True
    for k in range(3):
        dev.set_sample(20 + k, [2.0] * 6, [9] * 6, [False] * 6, [False] * 6)
        dev.tick(1_000_000 * (k + 1))  # seconds without a conversion: a frozen firmware raises nothing
    sample = board.read()
    assert sample.sequence == 1 and sample.timestamp_us == 10 and sample.ok
    np.testing.assert_allclose(sample.tensions_n, 1.0)
    dev.freeze = False
    dev.set_sample(30, [2.0] * 6, [9] * 6, [False] * 6, [False] * 6)
    assert board.read().sequence == 2


def test_stale_switch_and_stale_timeout(rig, bus):
    board = LoadCellBoard(bus)
    dev = rig.board
    dev.tick(0)
    dev.set_sample(0, [0.0] * 6, [0] * 6, [False] * 6, [False] * 6)
    dev.stale = True
    assert board.read().stale
    dev.stale = False
    assert not board.read().stale
    dev.tick(50_000)  # the default stale timeout is 50 ms: not yet more than it
    assert not board.read().stale
    dev.tick(50_001)
    assert board.read().stale
    dev.set_sample(1, [0.0] * 6, [0] * 6, [False] * 6, [False] * 6)  # a fresh conversion clears it
    assert not board.read().stale
    assert bus.write(100, 28, 1, 5)  # 5 ms
    dev.tick(56_000)
    assert board.read().stale


def test_watchdog_flags_a_host_that_stopped_reading(rig, bus):
    board = LoadCellBoard(bus)
    dev = rig.board
    dev.tick(0)
    board.set_watchdog_ms(20)
    assert not board.read().watchdog
    dev.tick(20_000)
    assert not board.read().watchdog  # read at 20 ms: the timer restarts there
    dev.tick(40_001)
    assert board.read().watchdog  # reported once ...
    assert not board.read().watchdog  # ... and cleared by that read
    dev.tick(70_000)
    board.set_watchdog_ms(0)  # disabled: never set
    dev.tick(10_000_000)
    assert not board.read().watchdog


def test_tare_waits_for_the_board(rig, bus):
    board = LoadCellBoard(bus)
    applied = []

    def physics():
        deadline = time.monotonic() + 10.0  # bounds a hang: the request comes within milliseconds
        while time.monotonic() < deadline:
            mask = rig.board.tare_requested()
            if mask:
                applied.append(mask)
                rig.board.clear_tare()
                return
            time.sleep(0.001)

    thread = threading.Thread(target=physics)
    thread.start()
    board.tare(0b000101)
    thread.join()
    assert applied == [0b000101]
    with pytest.raises(TimeoutError, match="tare"):
        board.tare(timeout_s=0.02)  # nobody applies it


def test_calibration_recovers_offset_and_gain():
    offset = np.array([1000.0, -2000.0, 50.0, 0.0, 123456.0, -7.0])
    gain = np.array([0.001, 0.002, -0.0015, 0.0005, 0.01, 0.003])  # N/count
    known = 9.81
    loaded = offset + known / gain
    cal = Calibration.from_measurements(offset, loaded, known)
    np.testing.assert_allclose(cal.offset_counts, offset)
    np.testing.assert_allclose(cal.gain_n_per_count, gain)
    np.testing.assert_allclose(cal.tensions_n(offset + 3.0 / gain), 3.0)
    with pytest.raises(ValueError, match=r"cells \[2\]"):
        Calibration.from_measurements(offset, np.where(np.arange(6) == 1, offset, loaded), known)


def test_calibrate_main_against_the_emulator(rig, tmp_path):
    """The CLI: tare, then the known weight on each cell in turn, averaged over new samples."""
    offset = np.array([8000, -3000, 150, 0, 52000, -900])
    gain = np.array([0.002, 0.001, 0.0025, 0.0012, 0.004, 0.0018])  # N/count
    known = 9.81
    load_n = np.zeros(6)
    generation = {"asked": 0, "published": 0}
    stop = threading.Event()
    rng = np.random.default_rng(5)

    def physics():
        t = 0
        while not stop.is_set():
            asked = generation["asked"]
            raw = np.round(offset + load_n / gain + rng.normal(0, 2, 6)).astype(np.int64)
            rig.board.set_sample(t, load_n, raw, [False] * 6, [False] * 6)
            generation["published"] = asked
            t += 1000
            time.sleep(0.0005)

    prompts = []

    def prompt(text):
        prompts.append(text)
        load_n[:] = 0
        if "cell" in text and "known weight" in text:
            load_n[int(text.split("cell ")[1].split()[0]) - 1] = known
        generation["asked"] += 1
        wait_for(lambda: generation["published"] == generation["asked"])  # a sample with the new load is out

    thread = threading.Thread(target=physics)
    thread.start()
    out = tmp_path / "cal.json"
    try:
        status = calibrate_main(
            ["loadcells", "--port", rig.path, "--known-n", str(known), "--samples", "20", "--out", str(out)],
            prompt=prompt,
            echo=lambda s: None,
        )
    finally:
        stop.set()
        thread.join()
    assert status == 0 and len(prompts) == 7
    cal = Calibration.load(out)
    np.testing.assert_allclose(cal.offset_counts, offset, atol=3)
    np.testing.assert_allclose(cal.gain_n_per_count, gain, rtol=0.01)
    board = LoadCellBoard(ServoBus(rig.path, servo_ids=()).open(), calibration=cal)
    raw = offset + 5.0 / gain
    rig.board.set_sample(0, [0.0] * 6, raw.astype(np.int64), [False] * 6, [False] * 6)
    np.testing.assert_allclose(board.read().tensions_n, 5.0, rtol=0.01)
    board.bus.close()


@pytest.mark.parametrize(
    "content, field",
    [
        ("not json", "not a valid JSON"),
        ("[]", "expected a JSON object"),
        ('{"format": "other"}', "'format'"),
        ('{"format": "tdcr-twin/loadcell-calibration/1", "gain_n_per_count": [1, 1, 1, 1, 1, 1]}', "offset_counts"),
        (
            '{"format": "tdcr-twin/loadcell-calibration/1", "offset_counts": [0, 0, 0, 0, 0],'
            ' "gain_n_per_count": [1, 1, 1, 1, 1, 1]}',
            "'offset_counts' must be a list of 6",
        ),
        (
            '{"format": "tdcr-twin/loadcell-calibration/1", "offset_counts": [0, 0, 0, 0, 0, 0],'
            ' "gain_n_per_count": [1, 1, NaN, 1, 1, 1]}',
            "non-finite",
        ),
        (
            '{"format": "tdcr-twin/loadcell-calibration/1", "offset_counts": [0, 0, 0, "x", 0, 0],'
            ' "gain_n_per_count": [1, 1, 1, 1, 1, 1]}',
            r"'offset_counts'\[3\]",
        ),
        (
            '{"format": "tdcr-twin/loadcell-calibration/1", "offset_counts": [0, 0, 0, 0, 0, 0],'
            ' "gain_n_per_count": [1, 1, 0, 1, 1, 1]}',
            "non-zero",
        ),
    ],
)
def test_malformed_calibration_file(tmp_path, content, field):
    path = tmp_path / "bad_cal.json"
    path.write_text(content)
    with pytest.raises(ValueError, match=field) as info:
        Calibration.load(path)
    assert "bad_cal.json" in str(info.value)


def test_calibration_file_round_trip(tmp_path):
    cal = Calibration(np.arange(6.0), np.full(6, 0.002), known_n=9.81)
    path = cal.save(tmp_path / "cal.json")
    assert json.loads(path.read_text())["format"] == "tdcr-twin/loadcell-calibration/1"
    again = Calibration.load(path)
    np.testing.assert_array_equal(again.offset_counts, cal.offset_counts)
    np.testing.assert_array_equal(again.gain_n_per_count, cal.gain_n_per_count)


def test_protocol_md_example(rig, sdk):
    """The byte-exact READ of the sample block and its reply in hardware/PROTOCOL.md."""
    port, _ = sdk
    rig.board.set("sequence", 0x0101)
    rig.board.set_sample(
        1_000_000, [12.34, 5.0, 0.0, 0.5, -0.2, 294.0], [123456, 50000, 0, 2500, -1000, 8388607],
        [False] * 5 + [True], [False] * 6,
    )
    request = bytes.fromhex("FF FF 64 04 02 20 2E 47")
    assert p.read_packet(100, 32, 46) == request
    expected = bytes.fromhex(
        "FF FF 64 30 00 02 01 40 42 0F 00 02 20 00 00"
        " D2 04 F4 01 00 00 32 00 EC FF D8 72"
        " 40 E2 01 00 50 C3 00 00 00 00 00 00 C4 09 00 00 18 FC FF FF FF FF 7F 00 F1"
    )
    port.clearPort()
    port.writePort(request)
    reply = b""
    deadline = time.monotonic() + 5.0  # bounds a hang: the reply comes within milliseconds
    while len(reply) < len(expected) and time.monotonic() < deadline:
        reply += port.readPort(len(expected) - len(reply))
    assert reply == expected
    doc = (Path(__file__).parents[1] / "hardware" / "PROTOCOL.md").read_text()
    assert "FF FF 64 04 02 20 2E 47" in doc and "D2 04  F4 01  00 00  32 00  EC FF  D8 72" in doc
