"""tdcr_twin/rig/ax12a.py: the AX-12A's facts in one SDK-free place, the datasheet's control table,
the position geometry and the moving-speed register, and every user reading them from there."""

import math
import subprocess
import sys

import numpy as np
import pytest

from tdcr_twin.rig import ax12a


def test_the_moving_speed_register_in_closed_form():
    no_load = 114 * 2 * math.pi / 60  # 114 rpm at 12 V
    assert ax12a.moving_speed_rad_s(0) == pytest.approx(no_load)  # 0: no speed control
    assert ax12a.moving_speed_rad_s(100) == pytest.approx(11.1 * 2 * math.pi / 60)  # 0.111 rpm a unit
    assert ax12a.moving_speed_rad_s(1023) == pytest.approx(1023 * 0.111 * 2 * math.pi / 60)  # 113.6 rpm: under the cap
    assert ax12a.moving_speed_rad_s(1100) == pytest.approx(no_load)  # 122 rpm asked: capped at the no-load speed
    np.testing.assert_allclose(ax12a.moving_speed_rad_s(np.array([0, 100, 2000])),
                               [no_load, 11.1 * 2 * math.pi / 60, no_load])
    assert isinstance(ax12a.moving_speed_rad_s(5), float)


def test_the_position_loop_holds_inside_its_margin_and_moves_at_most_its_speed():
    move = ax12a.position_loop_move(np.array([0.5, -1.0, 1.5, -40.0, 3.0]), 1.0, 2.0)
    # |e| <= margin: still (the margin's edge included); beyond it the whole error, up to the step
    np.testing.assert_array_equal(move, [0.0, 0.0, 1.5, -2.0, 2.0])
    # per-servo margins and steps broadcast; margin 0 and an infinite step: an ideal servo
    np.testing.assert_array_equal(ax12a.position_loop_move([5.0, 5.0], [0.0, 6.0], [np.inf, 1.0]), [5.0, 0.0])


def test_the_ax12a_facts_live_in_one_sdk_free_module_that_every_copy_agrees_with():
    from hardware.bus import servos
    from sim2real import identify

    assert ax12a.TICKS_PER_RAD == pytest.approx(1023 / math.radians(300.0))
    assert servos.RAD_PER_TICK is ax12a.RAD_PER_TICK and servos.ADDR_GOAL_POSITION == ax12a.ADDR_GOAL_POSITION == 30
    # sim2real, above hardware, takes the same constant (no copy of its own)
    assert identify.TICKS_PER_RAD is ax12a.TICKS_PER_RAD
    # the rig's configuration reads no SDK
    code = ("import sys, tdcr_twin.rig.config, tdcr_twin.rig.ax12a; "
            "sys.exit(int('dynamixel_sdk' in sys.modules or 'hardware.bus.servos' in sys.modules))")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_the_ax12a_control_table_is_the_datasheets_and_the_emulated_servo_is_laid_out_by_it():
    from hardware.emulator.devices import AX12A

    # ROBOTIS e-manual, AX-12A control table: the addresses the project uses, and their sizes
    datasheet = {"MODEL_NUMBER": (0, 2), "ID": (3, 1), "RETURN_DELAY": (5, 1), "CW_ANGLE_LIMIT": (6, 2),
                 "CCW_ANGLE_LIMIT": (8, 2), "STATUS_RETURN_LEVEL": (16, 1), "TORQUE_ENABLE": (24, 1),
                 "CW_COMPLIANCE_MARGIN": (26, 1), "CCW_COMPLIANCE_MARGIN": (27, 1), "CW_COMPLIANCE_SLOPE": (28, 1),
                 "CCW_COMPLIANCE_SLOPE": (29, 1), "GOAL_POSITION": (30, 2), "MOVING_SPEED": (32, 2),
                 "TORQUE_LIMIT": (34, 2), "PRESENT_POSITION": (36, 2), "PRESENT_SPEED": (38, 2),
                 "PRESENT_LOAD": (40, 2)}
    assert sorted(n[5:] for n in dir(ax12a) if n.startswith("ADDR_")) == sorted(datasheet)
    emulated = {reg.name: reg for reg in AX12A.TABLE}
    for name, (address, size) in datasheet.items():
        assert getattr(ax12a, f"ADDR_{name}") == address, name
        reg = emulated[name.lower()]
        assert (reg.address, reg.size) == (address, size), name
    assert ax12a.AX12A_MODEL_NUMBER == AX12A.MODEL_NUMBER == AX12A(1).get("model_number") == 12
    assert ax12a.TICKS_MAX == emulated["goal_position"].high == 1023
    # the emulator's side of the wire (packets, devices, bus) reads no SDK
    code = ("import sys, hardware.bus.protocol, hardware.emulator.devices, hardware.emulator.bus; "
            "sys.exit(int('dynamixel_sdk' in sys.modules or 'hardware.bus.servos' in sys.modules))")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
