import pytest

from tests.hardware.emulator.body import make_body


@pytest.fixture
def body():
    return make_body()
