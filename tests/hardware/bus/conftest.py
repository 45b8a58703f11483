"""Fixtures of the bus tests: the emulated rig, the raw SDK on its port, a ``ServoBus``."""


import pytest
from dynamixel_sdk import PacketHandler, PortHandler, port_handler

from hardware.bus.servos import ServoBus
from tests.hardware.bus.emulated import SERVO_IDS, Rig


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


