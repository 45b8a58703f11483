"""Kinematics and Jacobian validation (paper section 5.3): closed-form on synthetic logs, and
harmonic inputs on the emulator, where the FK error shrinks to the camera's accuracy once the
emulator is the nominal robot."""

import json
import os
import shutil
from dataclasses import replace
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from tests.hardware.emulated_runs import ATTEMPT_TIME_SCALES, RUN_ATTEMPTS, RUN_TIMEOUT_S, starved

from tdcr_twin.rig.config import RigConfig
from hardware.emulator import Emulator
from hardware.emulator.physics import EmulatorConfig
from tdcr_twin.pcc.kinematics import Kinematics
from sim2real.kinematics import from_log, validate_kinematics
from tdcr_twin.robot import preset

ROOT = Path(__file__).resolve().parents[2]


def harmonic_lengths(robot, t, amp_m=0.004, period=6.0):
    k = np.concatenate([np.arange(len(s.tendon_angles_deg)) for s in robot.segments])
    straight = Kinematics(robot).straight_lengths_m
    w = 2 * np.pi * t[:, None] / period - 2 * np.pi * k / 3
    return straight - amp_m * (1 + np.sin(w)) + amp_m  # the bias, as hardware.run applies it


def test_a_log_made_by_the_model_itself_validates_to_zero():
    robot = preset("long")
    t = np.arange(0, 12, 0.05)
    L = harmonic_lengths(robot, t)
    kin = Kinematics(robot)
    tip = np.array([kin.tip(x) for x in L])
    res = validate_kinematics(robot, t, L, tip)
    assert res.metrics["fk_rmse_m"]["norm"] < 1e-12
    speed = res.metrics["camera_speed_rms_m_s"]
    assert speed > 0.01 and res.metrics["velocity_rmse_m_s"]["norm"] < 0.01 * speed  # J dL/dt = dp/dt
    # a 2 mm camera offset is all offset: gone once the mean offset is removed
    shifted = validate_kinematics(robot, t, L, tip + [0.002, 0, 0])
    assert abs(shifted.metrics["fk_rmse_m"]["x"] - 0.002) < 1e-9
    assert shifted.metrics["fk_rmse_offset_removed_m"]["norm"] < 1e-9


def test_bad_inputs_are_refused():
    robot = preset("long")
    t = np.arange(0, 2, 0.05)
    L = harmonic_lengths(robot, t)
    tip = np.zeros((len(t), 3))
    with pytest.raises(ValueError, match="lengths"):
        validate_kinematics(robot, t, L[:, :5], tip)
    with pytest.raises(ValueError, match="finite"):
        validate_kinematics(robot, t, L, tip + np.nan)
    with pytest.raises(ValueError, match="window"):
        validate_kinematics(robot, t, L, tip, window=8)
    with pytest.raises(ValueError, match="increase"):
        validate_kinematics(robot, t[::-1], L, tip)


def test_harmonic_inputs_on_the_nominal_emulator_validate_to_the_cameras_accuracy(tmp_path):
    out = tmp_path / "kin"
    # A run that a loaded machine starved (a trip, too many late cycles: hardware.run's exit
    # status, passed on) did not record the harmonic inputs as they are meant; it is tried again
    # on a slower emulator, as in tests/hardware/test_run.py (ATTEMPT_TIME_SCALES), and the last attempt is
    # judged as it is. The validation works on the robot's clock, the same at any time scale.
    for attempt, scale in enumerate(ATTEMPT_TIME_SCALES, 1):
        cfg = EmulatorConfig.load(time_scale=scale, damping_scale=1.0, tendon_friction_n=0.0, backlash_rad=0.0,
                                  loadcell_noise_n=0.0, loadcell_drift_n_s=0.0)
        with Emulator(RigConfig.load(), cfg, out=tmp_path / "emulator") as emu:
            info = emu.start()
            assert info["time_scale"] == scale
            cmd = [sys.executable, "-m", "sim2real.cli", "validate-kinematics", "--robot", "long",
                   "--emulator", str(tmp_path / "emulator"), "--harmonic", "4,8,1", "--out", str(out)]
            shutil.rmtree(out, ignore_errors=True)
            proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=RUN_TIMEOUT_S * scale,
                                  env={**os.environ, "OMP_NUM_THREADS": "1"})
            off = torque_off(emu)
        summary = out / "summary.json"
        print(f"attempt {attempt} (time scale {scale:g}): exit {proc.returncode}")
        if attempt == RUN_ATTEMPTS or not (summary.exists() and starved(json.loads(summary.read_text()))):
            break
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert off
    m = json.loads((out / "kinematics.json").read_text())
    assert m["samples"] > 60
    # camera (about 0.4 mm) + the constant-curvature model against the twin's chain (about 0.2 %
    # of the length) + the servo-derived lengths' rounding
    assert m["fk_rmse_offset_removed_m"]["norm"] < 2.0e-3, m
    assert (out / "kinematics.png").exists()
    # the same log against a wrong description (tendon holes 20 % closer to the backbone):
    # the check notices
    long = preset("long")
    wrong = replace(long, segments=tuple(replace(sg, pitch_radius_m=0.8 * sg.pitch_radius_m) for sg in long.segments))
    bad = from_log(wrong, out / "log.csv").metrics["fk_rmse_offset_removed_m"]["norm"]
    assert bad > 4 * m["fk_rmse_offset_removed_m"]["norm"], (bad, m)


def torque_off(emu) -> bool:
    with emu.lock:
        return not any(s.torque_enabled() for s in emu.servos)
