"""The emulated robot's body, stepped by hand (no threads): the AX-12A servo model, the free
shaft with the torque off, backlash, the torque-limit register, the load cells' tare mask and
the present-load encoding."""

import threading

import numpy as np
import pytest

from hardware.config import TICKS_PER_RAD, RigConfig
from hardware.emulator.devices import AX12A, LoadCellBoardDevice
from hardware.ax12a import NO_LOAD_SPEED_RAD_S as AX12A_NO_LOAD_SPEED_RAD_S
from hardware.emulator.physics import EmulatorConfig, RobotBody


@pytest.fixture
def body():
    rig = RigConfig.load()
    lock = threading.RLock()
    servos = [AX12A(i, lock=lock) for i in rig.servos.ids]
    board = LoadCellBoardDevice(rig.board_id, lock=lock)
    cfg = EmulatorConfig(loadcell_noise_n=0.0, loadcell_drift_n_s=0.0, backlash_rad=0.0, tendon_friction_n=0.0)
    b = RobotBody(rig, cfg, servos, board, lock)
    b.settle_slack(0.2)
    return b


def command(body, goals, *, torque=True):
    with body.lock:
        for s, g in zip(body.servos, goals, strict=True):
            s.set("torque_enable", int(torque))
            s.set("goal_position", int(g))


def run(body, seconds):
    for _ in range(int(round(seconds / body.cfg.timestep_s))):
        body.step()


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


def test_bad_emulator_configs_are_refused(tmp_path):
    with pytest.raises(ValueError, match="time_scale must be > 0"):
        EmulatorConfig(time_scale=0.0)
    with pytest.raises(ValueError, match="backlash_rad must be >= 0"):
        EmulatorConfig(backlash_rad=-1.0)
    f = tmp_path / "emu.toml"
    f.write_text("damping = 2.0\n")
    with pytest.raises(ValueError, match="unknown key 'damping'"):
        EmulatorConfig.load(f)
