"""The emulated robot's body stepped by hand (no threads), for the tests of the emulator's
physics and devices: ``make_body()`` (no noise, drift, backlash or tendon friction, slack
settled), ``command`` (torque and goals) and ``run`` (physics steps for some seconds)."""

import threading

from tdcr_twin.rig.config import RigConfig
from hardware.emulator.devices import AX12A, LoadCellBoardDevice
from hardware.emulator.physics import EmulatorConfig, RobotBody


def make_body() -> RobotBody:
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
