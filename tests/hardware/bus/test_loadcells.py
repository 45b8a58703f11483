"""The load-cell board (hardware.bus.loadcells) through the unmodified dynamixel_sdk client
against the emulated bus: its sample block, thresholds, faults, tare and calibration, and the
byte-exact example of hardware/PROTOCOL.md."""

import json
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from hardware.bus import protocol as p
from hardware.bus.loadcells import MODEL_NUMBER, Calibration, LoadCellBoard, calibrate_main
from hardware.bus.servos import ServoBus
from tests.hardware.bus.emulated import wait_for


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
    doc = (Path(__file__).parents[3] / "hardware" / "PROTOCOL.md").read_text()
    assert "FF FF 64 04 02 20 2E 47" in doc and "D2 04  F4 01  00 00  32 00  EC FF  D8 72" in doc
