"""Six AX-12A servos and the load-cell board (ID 100) on an emulated bus on a real
pseudo-terminal, for the bus tests."""

import threading
import time

from hardware.emulator.bus import EmulatedBus
from hardware.emulator.devices import AX12A, LoadCellBoardDevice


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

