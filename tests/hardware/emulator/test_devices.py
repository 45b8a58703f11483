"""hardware/emulator/devices.py through the stepped body: the load-cell board's tare mask and
the servos' present-load encoding."""

import numpy as np

from tests.hardware.emulator.body import command, run


def test_tare_zeroes_the_requested_cells_only_and_load_reads_the_winding_direction(body):
    zero = np.array(body.rig.servos.zero_ticks)
    command(body, zero + 200)
    run(body, 1.0)
    with body.lock:
        before = np.array([body.board.get(f"tension_{i + 1}") for i in range(6)]) / 100
        body.board.set("tare", 0b000101)  # cells 1 and 3
    body.step()
    with body.lock:
        after = np.array([body.board.get(f"tension_{i + 1}") for i in range(6)]) / 100
        loads = [s.get("present_load") for s in body.servos]
    assert np.all(before > 3.0)
    assert abs(after[0]) < 0.05 and abs(after[2]) < 0.05
    assert np.allclose(after[[1, 3, 4, 5]], before[[1, 3, 4, 5]], atol=0.1)
    assert all(0 < ld < 1024 for ld in loads)  # a CCW (winding) load: bit 10 clear
