"""The unmodified dynamixel_sdk client and ServoBus (hardware.bus.servos) against the emulated bus on a
real pseudo-terminal: six AX-12A servos and the load-cell board (ID 100).

Every deliberately unanswered request costs the SDK's reply timeout (about 34 ms at 1 Mbps),
so the tests keep those few."""

import time

import numpy as np
import pytest
from dynamixel_sdk import COMM_RX_TIMEOUT, COMM_SUCCESS

from hardware.bus import protocol as p
from hardware.bus.loadcells import MODEL_NUMBER
from hardware.bus.servos import BusError
from tests.hardware.bus.emulated import SERVO_IDS, wait_for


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


