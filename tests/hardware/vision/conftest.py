"""Fixtures of the vision tests: the twin's scene with its virtual tip cameras (``rig``)."""

import pytest

from hardware.emulator.video import VirtualCameras
from tdcr_twin.robot import preset
from tdcr_twin.sim.twin import Twin
from tests.hardware.vision.scenes import HEIGHT, WIDTH


@pytest.fixture(scope="module")
def rig():
    twin = Twin(preset("default"), scene=True)
    cams = VirtualCameras(twin, width=WIDTH, height=HEIGHT)
    yield twin, cams
    cams.close()
