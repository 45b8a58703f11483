"""Protocol 1.0 packets byte by byte (checksums computed by hand in the comments), the
incremental parser on garbage and split streams, and the servo tick/angle/length maps."""

import math

import numpy as np
import pytest
from dynamixel_sdk import GroupSyncWrite, PacketHandler

from hardware.bus import protocol as p
from hardware.bus.servos import RAD_PER_TICK, ServoGeometry, decode_signed_magnitude


def test_ping_of_id_1():
    # ~(0x01 + 0x02 + 0x01) & 0xFF = ~0x04 = 0xFB
    assert p.ping_packet(1) == bytes.fromhex("FF FF 01 02 01 FB")
    assert p.checksum(b"\x01\x02\x01") == 0xFB


def test_broadcast_torque_off():
    # WRITE 0 to address 24 on 0xFE: ~(0xFE + 0x04 + 0x03 + 0x18 + 0x00) = ~0x11D -> 0xE2
    assert p.write_packet(p.BROADCAST_ID, 24, b"\x00") == bytes.fromhex("FF FF FE 04 03 18 00 E2")


def test_read_present_position():
    # READ 2 bytes at 36 (0x24) of ID 1: ~(1 + 4 + 2 + 0x24 + 2) = ~0x2D = 0xD2
    assert p.read_packet(1, 36, 2) == bytes.fromhex("FF FF 01 04 02 24 02 D2")


GOALS = {1: 300, 2: 400, 3: 500, 4: 600, 5: 700, 6: 800}
# params 1E 02, then ID lo hi: 300 = 01 2C, 400 = 01 90, 500 = 01 F4, 600 = 02 58, 700 = 02 BC, 800 = 03 20
# LEN = (2 + 1) * 6 + 4 = 22 = 0x16
# sum = FE + 16 + 83 + 1E + 02 + (1+2+3+4+5+6) + (2C+01+90+01+F4+01+58+02+BC+02+20+03) = 0x4BA -> CHK ~0xBA = 0x45
SYNC_GOALS = bytes.fromhex(
    "FF FF FE 16 83 1E 02"
    " 01 2C 01  02 90 01  03 F4 01  04 58 02  05 BC 02  06 20 03"
    " 45"
)


def test_sync_write_of_six_goal_positions():
    packet = p.sync_write_packet(30, 2, {i: v.to_bytes(2, "little") for i, v in GOALS.items()})
    assert packet == SYNC_GOALS
    address, length, blocks = p.parse_sync_write(packet[5:-1])
    assert (address, length) == (30, 2)
    assert {i: int.from_bytes(b, "little") for i, b in blocks.items()} == GOALS


class _CapturePort:
    """Just enough of a PortHandler for the SDK to hand over the bytes it would send."""

    is_using = False

    def __init__(self):
        self.sent = b""

    def clearPort(self):  # noqa: N802 - the SDK's name
        pass

    def writePort(self, packet):  # noqa: N802
        self.sent += bytes(packet)
        return len(packet)


def test_sync_write_matches_the_sdk():
    port = _CapturePort()
    group = GroupSyncWrite(port, PacketHandler(1.0), 30, 2)
    for i, v in GOALS.items():
        assert group.addParam(i, [v & 0xFF, v >> 8])
    group.txPacket()
    assert port.sent == SYNC_GOALS


def test_status_packets():
    # AX-12A answering a PING: ~(1 + 2 + 0) = 0xFC
    assert p.status_packet(1, 0) == bytes.fromhex("FF FF 01 02 00 FC")
    # present position 512 = 00 02: ~(1 + 4 + 0 + 0x00 + 0x02) = ~0x07 = 0xF8
    assert p.status_packet(1, 0, b"\x00\x02") == bytes.fromhex("FF FF 01 04 00 00 02 F8")
    # instruction error on ID 3: ~(3 + 2 + 0x40) = ~0x45 = 0xBA
    assert p.status_packet(3, p.ERR_INSTRUCTION) == bytes.fromhex("FF FF 03 02 40 BA")
    assert p.error_names(p.ERR_RANGE | p.ERR_OVERLOAD) == ["range", "overload"]


@pytest.mark.parametrize(
    "call",
    [
        lambda: p.instruction_packet(255, p.PING),
        lambda: p.status_packet(p.BROADCAST_ID, 0),
        lambda: p.status_packet(1, 0x80),
        lambda: p.read_packet(1, 36, 0),
        lambda: p.write_packet(1, 300, b"\x00"),
        lambda: p.instruction_packet(1, p.WRITE, bytes(247)),
        lambda: p.sync_write_packet(30, 2, {1: b"\x00"}),
    ],
)
def test_builders_refuse_impossible_packets(call):
    with pytest.raises(ValueError):
        call()


def test_parser_resynchronizes_on_garbage():
    ping, read = p.ping_packet(1), p.read_packet(2, 36, 2)
    stream = b"\x00\x13\xff" + ping + b"\xff\xff\xff" + read + b"\xaa"
    parser = p.PacketParser()
    packets = parser.feed(stream)
    assert [pk.raw for pk in packets] == [ping, read]
    assert all(pk.checksum_ok for pk in packets)
    assert (packets[1].device_id, packets[1].code, packets[1].params) == (2, p.READ, b"\x24\x02")
    # 00 13 and the first FF of FF FF FF before the ping; the three FF before the read's FF FF; AA
    assert parser.garbage_bytes == 3 + 3 + 1
    assert parser.pending == 0


def test_parser_skips_a_header_with_an_impossible_length():
    ping = p.ping_packet(4)
    parser = p.PacketParser()
    # FF FF 01 FF: LEN 255 is impossible (> 246), as is LEN 0 in FF FF 01 00
    packets = parser.feed(b"\xff\xff\x01\xff" + b"\xff\xff\x01\x00" + ping)
    assert [pk.raw for pk in packets] == [ping]
    assert parser.length_errors == 2


def test_parser_completes_a_split_stream():
    packets = [p.ping_packet(1), p.sync_write_packet(30, 2, {1: b"\x00\x02", 2: b"\x10\x01"}), p.status_packet(100)]
    stream = b"".join(packets)
    for chunk in (1, 2, 3, 7):
        parser = p.PacketParser()
        out = []
        for i in range(0, len(stream), chunk):
            out += parser.feed(stream[i : i + chunk])
        assert [pk.raw for pk in out] == packets
        assert parser.pending == 0 and parser.garbage_bytes == 0


def test_parser_reports_checksum_failures():
    bad = bytearray(p.read_packet(1, 36, 2))
    bad[-1] ^= 0x01
    good = p.ping_packet(2)
    parser = p.PacketParser()
    packets = parser.feed(bytes(bad) + good)
    assert len(packets) == 2
    assert not packets[0].checksum_ok and packets[0].device_id == 1
    assert packets[0].received_checksum == 0xD3 and packets[0].expected_checksum == 0xD2
    assert packets[1].checksum_ok and packets[1].raw == good
    assert parser.checksum_failures == 1


def test_parser_reset_drops_a_partial_frame():
    parser = p.PacketParser()
    assert parser.feed(p.read_packet(1, 36, 2)[:5]) == []
    assert parser.pending == 5
    parser.reset()
    assert parser.feed(p.ping_packet(1))[0].device_id == 1


# ------------------------------------------------------------------ conversions
def test_tick_angle_scale():
    assert ServoGeometry.ticks_to_angle(0) == 0.0
    assert ServoGeometry.ticks_to_angle(1023) == pytest.approx(math.radians(300))
    assert RAD_PER_TICK == pytest.approx(math.radians(300) / 1023)
    assert ServoGeometry.angle_to_ticks(math.radians(150)) == pytest.approx(511.5)


@pytest.mark.parametrize("direction", [+1, -1])
def test_length_maps_round_trip(direction):
    geometry = ServoGeometry(pulley_radius_m=0.012, zero_tick=512, direction=direction)
    ticks = np.random.default_rng(3).uniform(0, 1023, size=50)
    lengths = geometry.ticks_to_length(ticks)
    np.testing.assert_allclose(geometry.length_to_ticks(lengths), ticks, atol=1e-9)
    angles = geometry.ticks_to_angle(ticks)
    np.testing.assert_allclose(geometry.length_to_angle(geometry.angle_to_length(angles)), angles, atol=1e-12)
    assert geometry.ticks_to_length(512) == 0.0


def test_winding_shortens_the_tendon():
    geometry = ServoGeometry(pulley_radius_m=0.01, zero_tick=512)
    # 100 ticks more = 100 * 300/1023 deg of winding: r * dtheta shorter
    expected = -0.01 * 100 * RAD_PER_TICK
    assert geometry.ticks_to_length(612) == pytest.approx(expected)
    assert ServoGeometry(0.01, 512, direction=-1).ticks_to_length(612) == pytest.approx(-expected)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(pulley_radius_m=0.0, zero_tick=512),
        dict(pulley_radius_m=-0.01, zero_tick=512),
        dict(pulley_radius_m=float("nan"), zero_tick=512),
        dict(pulley_radius_m=0.01, zero_tick=1024),
        dict(pulley_radius_m=0.01, zero_tick=512, direction=0),
    ],
)
def test_geometry_validates(kwargs):
    with pytest.raises(ValueError):
        ServoGeometry(**kwargs)


def test_conversions_refuse_out_of_range():
    geometry = ServoGeometry(0.01, 512)
    with pytest.raises(ValueError):
        ServoGeometry.ticks_to_angle(1024)
    with pytest.raises(ValueError):
        ServoGeometry.ticks_to_angle(float("nan"))
    with pytest.raises(ValueError):
        geometry.length_to_ticks(1.0)  # a metre of tendon is far beyond 300 degrees of a 1 cm pulley


def test_signed_magnitude_registers():
    assert decode_signed_magnitude(0x0000) == 0
    assert decode_signed_magnitude(0x01FF) == 511
    assert decode_signed_magnitude(0x0400 | 0x01FF) == -511
    assert decode_signed_magnitude(0x07FF) == -1023
