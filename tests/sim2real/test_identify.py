"""System identification from a log: a synthetic log made by the replay itself with known
parameters is fitted back to them, the held-out error falls, and the outputs load."""

import csv
import json
import re

import numpy as np
import pytest

from hardware.log import COLUMNS
from sim2real import cli
from hardware.run import step_windings
from sim2real.identify import PARAMETERS, TICKS_PER_RAD, LogReplay, ServoDrive, identify
from tdcr_twin.control.baselines import COMPLIANCE_BASELINES, make_controller
from tdcr_twin.validation.replay import play
from tdcr_twin.robot import load, preset

DRIVE = ServoDrive(pulley_radius_m=0.015, zero_ticks=(500,) * 6, direction=1, series_stiffness_n_m=3000.0)


def write_log(path, t, goals, tips):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for k in range(len(t)):
            row = {c: "" for c in COLUMNS}
            row.update(t_s=f"{t[k]:.6f}", phase="harmonic", cycle=k, tip_valid=1, tip_age_s=0.0)
            for i, a in enumerate("xyz"):
                row[f"tip_{a}_m"] = f"{tips[k, i]:.9f}"
            for i in range(6):
                row[f"goal{i + 1}"] = int(goals[k, i])
                row[f"pos{i + 1}"] = int(goals[k, i])
            w.writerow([row[c] for c in COLUMNS])


PHASE = 2 * np.pi * np.array([0, 1, 2, 0, 1, 2]) / 3


def harmonic(t):
    return 0.3 * (1 + np.sin(2 * np.pi * t[:, None] / 2.5 - PHASE))  # rad, around a taut bias


def steps(t):
    """hardware.run's step input (0.6 s holds) after 0.5 s at a taut bias [rad]."""
    return 0.05 + np.array([step_windings(tau - 0.5, 0.25, 0.6, PHASE) if tau >= 0.5 else np.zeros(6) for tau in t])


def synthetic(tmp_path, truth, seconds=6.0, windings=harmonic, drive=DRIVE):
    """Goals and camera samples every 10 ms, tips from the replay with ``truth``."""
    t = np.arange(0, seconds, 0.01)
    goals = np.round(500 + windings(t) * TICKS_PER_RAD).astype(int)
    path = tmp_path / "log.csv"
    write_log(path, t, goals, np.column_stack([t, t, t]))  # placeholders: every row a new sample
    replay = LogReplay(preset("long"), drive, path)
    theta = np.zeros(len(PARAMETERS))
    for name, v in truth.items():
        i = PARAMETERS.index(name)
        theta[i] = np.log(v) if i < 2 else v
    tips_at_cam = replay.tips(theta)
    tips = np.zeros((len(t), 3))
    for j, tc in enumerate(replay.t_cam):  # every row is a camera sample here
        tips[np.searchsorted(t, tc)] = tips_at_cam[j]
    write_log(path, t, goals, tips + np.random.default_rng(0).normal(0, 2e-4, tips.shape))  # camera noise
    return path


def test_a_known_parameter_set_is_recovered_from_a_synthetic_log(tmp_path):
    truth = {"stiffness_scale": 1.3, "damping_scale": 2.0}
    path = synthetic(tmp_path, truth)
    replay = LogReplay(preset("long"), DRIVE, path)
    ident = identify(replay, fit=("stiffness_scale", "damping_scale"), max_nfev=30)
    v = ident.values()
    assert v["stiffness_scale"] == pytest.approx(1.3, rel=0.03)
    assert v["damping_scale"] == pytest.approx(2.0, rel=0.05)
    r = ident.rmse_m
    assert r["fitted"]["held_out"] < 0.5 * r["nominal"]["held_out"]
    assert r["fitted"]["held_out"] < 5e-4  # down to the camera noise


def test_damping_and_camera_delay_separate_on_step_inputs(tmp_path):
    # on a slow harmonic a delay and damping both only shift the phase; the overshoot and
    # ringing of step responses are the damping's alone
    truth = {"damping_scale": 1.8, "camera_delay_s": 0.02}
    drive = ServoDrive(0.015, (500,) * 6, 1, 3000.0, compliance_margin_ticks=1, speed_rad_s=11.9)
    path = synthetic(tmp_path, truth, seconds=4.1, windings=steps, drive=drive)
    replay = LogReplay(preset("long"), drive, path)
    ident = identify(replay, fit=("damping_scale", "camera_delay_s"), max_nfev=25)
    v = ident.values()
    assert v["damping_scale"] == pytest.approx(1.8, rel=0.05)
    assert v["camera_delay_s"] == pytest.approx(0.02, abs=2e-3)
    assert ident.rmse_m["fitted"]["held_out"] < 0.5 * ident.rmse_m["nominal"]["held_out"]


def test_servo_model_holds_within_the_margin_and_keeps_to_its_speed():
    drive = ServoDrive(0.015, (500,) * 6, 1, 3000.0, compliance_margin_ticks=1, speed_rad_s=2.0)
    t = np.arange(0.0, 0.1, 0.01)
    ramp = np.repeat((500 + np.arange(10))[:, None], 6, axis=1)  # one tick a cycle
    shaft = drive.shaft_ticks(t, ramp, t)[:, 0]
    # moves only once the goal is two ticks away (more than the margin), then all the way
    np.testing.assert_array_equal(shaft, [500, 500, 502, 502, 504, 504, 506, 506, 508, 508])
    big = np.repeat(np.array([[500], [700]]), 6, axis=1)
    times = np.arange(0.0, 0.6, 0.005)
    shaft = drive.shaft_ticks([0.0, 0.01], big, times)[:, 0]
    per_step = 2.0 * TICKS_PER_RAD * 0.005
    assert np.max(np.diff(shaft)) == pytest.approx(per_step) and 699 <= shaft[-1] <= 700  # stops inside the margin
    assert np.argmax(shaft >= 699) == int(np.ceil(199 / per_step)) + 1  # moving from the step at 10 ms
    ideal = ServoDrive(0.015, (500,) * 6, 1, 3000.0)
    np.testing.assert_array_equal(ideal.shaft_ticks(t, ramp, t), ramp)


def test_play_operator_on_a_triangle():
    x = np.concatenate([np.arange(2, 5.0), np.arange(5.0, -1, -1)])[:, None]
    # from the log's first row (as LogReplay starts the servo's backlash): the output lags the
    # input by half the width, and holds for a width after each reversal
    np.testing.assert_array_equal(play(x, 2.0, initial=x[0])[:, 0], [2, 2, 3, 4, 4, 4, 3, 2, 1])
    np.testing.assert_array_equal(play(x, 2.0)[:, 0], [1, 2, 3, 4, 4, 4, 3, 2, 1])  # from rest: one step behind at first
    np.testing.assert_array_equal(play(x, 0.0, initial=x[0]), x)


def test_identify_command_writes_files_the_twin_loads(tmp_path, capsys):
    path = synthetic(tmp_path, {"stiffness_scale": 0.8}, seconds=4.0)
    rig = tmp_path / "rig.toml"
    rig.write_text("[servos]\npulley_radius_m = 0.015\nzero_ticks = [500, 500, 500, 500, 500, 500]\n"
                   "[inner]\nseries_stiffness_n_m = 3000.0\n")
    out = tmp_path / "id"
    assert cli.main(["identify", "--log", str(path), "--robot", "long", "--rig", str(rig), "--fit",
                     "stiffness_scale", "--max-nfev", "15", "--out", str(out)]) == 0
    summary = json.loads((out / "identified.json").read_text())
    assert summary["values"]["stiffness_scale"] == pytest.approx(0.8, rel=0.03)
    fitted = load(out / "robot.toml")
    assert fitted.backbone.youngs_modulus_pa == pytest.approx(0.8 * preset("long").backbone.youngs_modulus_pa,
                                                              rel=0.03)
    assert "stiffness_scale" in (out / "emulator.toml").read_text() and (out / "identify.png").exists()
    # the fitted robot says it was identified from long, and the controllers take long's baselines
    assert fitted.name == "long_identified" and "Identified from robot 'long'" in fitted.notes
    # progress after every 10 replays of the fit: the count, the best training RMSE so far, seconds
    progress = re.findall(r"^identify: (\d+) replays, best training tip RMSE ([\d.]+) mm, \d+ s$",
                          capsys.readouterr().err, flags=re.M)
    assert progress and [int(n) for n, _ in progress] == [10 * (k + 1) for k in range(len(progress))]
    assert [float(r) for _, r in progress] == sorted((float(r) for _, r in progress), reverse=True)
    for plant in ("pcc", "twin"):
        tuner, _ = make_controller("fixed", fitted.name, plant)
        own = tuner.gains(np.zeros(12), np.zeros(3)).as_vector()
        np.testing.assert_array_equal(own, COMPLIANCE_BASELINES["long"][plant]["fixed"])
        assert not np.array_equal(own, COMPLIANCE_BASELINES["default"][plant]["fixed"])
    err = capsys.readouterr().err
    assert "robot 'long_identified' was identified from 'long'" in err and "default arm" not in err


def test_bad_inputs_are_refused(tmp_path):
    path = synthetic(tmp_path, {}, seconds=2.0)
    replay = LogReplay(preset("long"), DRIVE, path)
    with pytest.raises(ValueError, match="unknown parameter"):
        identify(replay, fit=("stiffnes",))
    with pytest.raises(ValueError, match=r"progress_every must be an integer >= 0 \(0: no progress lines\), got -1"):
        identify(replay, progress_every=-1)
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,tip_x_m\n0,0\n")
    with pytest.raises(ValueError, match="not a hardware log"):
        LogReplay(preset("long"), DRIVE, bad)
    rig = tmp_path / "rig.toml"
    rig.write_text("[servos]\npulley_radius_m = 0.015\nzero_ticks = [500, 500, 500, 500, 500, 500]\n")
    with pytest.raises(ValueError, match="series_stiffness_n_m"):
        ServoDrive.from_rig_toml(rig)
