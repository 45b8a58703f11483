"""hardware/emulator/physics.py, the emulated robot's body stepped by hand (no threads): the
AX-12A servo model, the free shaft with the torque off, backlash, the torque-limit register,
and emulator configurations that are refused."""

import threading

import numpy as np
import pytest

from tdcr_twin.rig.config import TICKS_PER_RAD, RigConfig
from hardware.emulator.devices import AX12A, LoadCellBoardDevice
from tdcr_twin.rig.ax12a import NO_LOAD_SPEED_RAD_S as AX12A_NO_LOAD_SPEED_RAD_S
from hardware.emulator.physics import EmulatorConfig, RobotBody
from tests.hardware.emulator.body import command, run


def test_a_servo_moves_at_its_speed_limit_and_stops_inside_the_margin(body):
    zero = np.array(body.rig.servos.zero_ticks)
    start = body.shaft.copy()
    command(body, zero + 300)
    run(body, 0.05)
    moved = body.shaft - start
    assert np.allclose(moved, AX12A_NO_LOAD_SPEED_RAD_S * 0.05, rtol=0.02)  # 10 steps at 11.9 rad/s
    run(body, 1.0)
    with body.lock:
        present = np.array([s.get("present_position") for s in body.servos])
    assert np.all(np.abs(present - (zero + 300)) <= 1)  # compliance margin 1 tick
    assert np.all(body.tension > 5.0)  # wound 300 ticks = 23 mm of tendon: in tension


def test_torque_off_lets_the_tendon_unwind_the_pulley(body):
    zero = np.array(body.rig.servos.zero_ticks)
    command(body, zero + 200)
    run(body, 1.0)
    assert np.all(body.tension > 3.0)
    command(body, zero + 200, torque=False)
    run(body, 1.0)
    assert np.all(body.tension < 0.05)


def test_backlash_holds_the_pulley_until_the_dead_band_is_crossed():
    rig = RigConfig.load()
    lock = threading.RLock()
    servos = [AX12A(i, lock=lock) for i in rig.servos.ids]
    b = RobotBody(rig, EmulatorConfig(backlash_rad=0.05, loadcell_noise_n=0.0), servos,
                  LoadCellBoardDevice(rig.board_id, lock=lock), lock)
    zero = np.array(rig.servos.zero_ticks)
    command(b, zero + 100)
    run(b, 0.5)
    pulley = b.pulley.copy()
    assert np.allclose(b.shaft - pulley, 0.025, atol=1e-9)  # dragged: the far side of the band
    back = int(round(0.04 * TICKS_PER_RAD))  # reverse by less than the band
    command(b, zero + 100 - back)
    run(b, 0.5)
    assert np.allclose(b.pulley, pulley) and not np.allclose(b.shaft, pulley + 0.025)


def test_the_torque_limit_register_caps_the_tension_a_servo_can_wind(body):
    zero = np.array(body.rig.servos.zero_ticks)
    with body.lock:
        body.servos[0].set("torque_limit", 102)  # 10 %: 0.15 N m on a 15 mm pulley = 10 N
    command(body, zero + np.array([500, 0, 0, 0, 0, 0]))
    run(body, 1.5)
    cap = 1.5 * 102 / 1023 / body.rig.servos.pulley_radius_m
    assert cap * 0.9 < body.tension[0] < cap * 1.3


def test_bad_emulator_configs_are_refused(tmp_path):
    with pytest.raises(ValueError, match="time_scale must be > 0"):
        EmulatorConfig(time_scale=0.0)
    with pytest.raises(ValueError, match="backlash_rad must be >= 0"):
        EmulatorConfig(backlash_rad=-1.0)
    f = tmp_path / "emu.toml"
    f.write_text("damping = 2.0\n")
    with pytest.raises(ValueError, match="unknown key 'damping'"):
        EmulatorConfig.load(f)
