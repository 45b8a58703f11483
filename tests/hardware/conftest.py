"""Fixtures of the hardware tests: emulators started on demand and stopped after the test."""

import pytest

from tdcr_twin.rig.config import RigConfig
from hardware.emulator import Emulator
from hardware.emulator.physics import EmulatorConfig
from tests.hardware.emulated_runs import TIME_SCALE


@pytest.fixture
def emulator(tmp_path, request):
    """``start(faults=(), time_scale=the test module's TIME_SCALE, **config)``: an emulator,
    stopped after the test."""
    default = getattr(request.module, "TIME_SCALE", TIME_SCALE)
    emus = []

    def start(faults=(), time_scale=default, **cfg):
        emu = Emulator(RigConfig.load(), EmulatorConfig.load(time_scale=time_scale, **cfg), faults=faults,
                       out=tmp_path / "emulator")
        emus.append(emu)
        emu.start()
        return emu

    yield start
    for emu in emus:
        emu.stop()
