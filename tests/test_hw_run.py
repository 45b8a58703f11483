"""End to end on the emulator: ``python -m hardware.run`` (a separate process, as on the robot)
drives the emulated arm through the pseudo-terminal and the MJPEG cameras; each injected
fault gives its documented reaction, and every run, tripped or not, ends with the torque off
as the emulated servos' torque-enable registers show."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hardware.config import RigConfig
from hardware.emulator.__main__ import Emulator, Fault
from hardware.emulator.physics import EmulatorConfig
from hardware.log import load_log

ROOT = Path(__file__).resolve().parents[1]
TIME_SCALE = 2.0  # the emulator and the controller share two cores with the test runner


@pytest.fixture
def emulator(tmp_path):
    emus = []

    def start(faults=(), **cfg):
        emu = Emulator(RigConfig.load(), EmulatorConfig.load(time_scale=TIME_SCALE, **cfg), faults=faults,
                       out=tmp_path / "emulator")
        emus.append(emu)
        emu.start()
        return emu

    yield start
    for emu in emus:
        emu.stop()


def start_run(emu, out: Path, *args) -> subprocess.Popen:
    """``python -m hardware.run`` against ``emu`` in its own process."""
    info = emu.info
    cmd = [sys.executable, "-m", "hardware.run", "--port", info["port"], "--cameras", ",".join(info["cameras"]),
           "--camera-models", ",".join(info["camera_models"]), "--time-scale", str(TIME_SCALE),
           "--out", str(out), "--no-progress", *args]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(proc: subprocess.Popen, out: Path, timeout_s: float = 240) -> tuple[int, dict, str]:
    """Wait for the run; (exit status, summary.json, standard error)."""
    try:
        _, stderr = proc.communicate(timeout=timeout_s)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, json.loads((out / "summary.json").read_text()), stderr


def run_controller(emu, out: Path, *args):
    return finish(start_run(emu, out, *args), out)


def torque_enabled(emu) -> list[bool]:
    with emu.lock:
        return [s.torque_enabled() for s in emu.servos]


def test_follows_a_shortened_eq17_circle_with_camera_feedback_and_ends_torque_off(emulator, tmp_path):
    emu = emulator()
    code, summary, stderr = run_controller(emu, tmp_path / "run", "--trajectory", "eq17", "--controller", "drl",
                                           "--duration", "3", "--preroll-s", "6")
    assert code == 0, stderr[-3000:]
    assert summary["status"] == "done" and summary["torque_off_confirmed"] is True
    assert not any(torque_enabled(emu))
    log = load_log(tmp_path / "run" / "log.csv")
    phase = np.array(log["phase"])
    track = phase == "track"
    t_track = log["t_s"][track]
    assert t_track[-1] - t_track[0] >= 2.9 and track.sum() >= 150  # 3 s of board time, cycles of 10 ms
    # camera feedback throughout: a new valid tip on most outer cycles (the cameras run at
    # 20 fps against a 20 Hz outer loop) and never a gap near the 0.5 s trip
    valid = log["tip_valid"][track] == 1
    assert np.mean(valid) > 0.6
    t_valid = t_track[valid]
    assert np.max(np.diff(t_valid)) < 0.3
    # the controller moved the arm onto the circle: camera error well below the circle's size
    rmse_mm = summary["metrics"]["rmse_m"]["norm"] * 1e3
    assert rmse_mm < 15.0, rmse_mm
    # the camera agrees with the twin's own marker position (checked at the end of the run)
    assert (tmp_path / "run" / "tracking.png").exists() and (tmp_path / "run" / "results.md").exists()


def wait_for_phase(proc: subprocess.Popen, log_path: Path, phase: str, timeout_s: float = 120.0) -> None:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end and proc.poll() is None:
        if log_path.exists() and f",{phase}," in log_path.read_text():
            return
        time.sleep(0.2)
    _, stderr = proc.communicate(timeout=30) if proc.poll() is None else ("", proc.stderr.read())
    raise AssertionError(f"the run never reached {phase}: {stderr[-3000:]}")


def run_with_fault(emu, out: Path, kind: str, args: tuple, length_s: float, *extra):
    """Start a run on fixed gains, inject the fault once it tracks; (status, summary, stderr)."""
    proc = start_run(emu, out, "--trajectory", "eq17", "--controller", "fixed", "--preroll-s", "1", *extra)
    wait_for_phase(proc, out / "log.csv", "track")
    now = emu.body.twin.time_s
    emu.faults.append(Fault(kind, args, now, now + length_s))
    return finish(proc, out)


@pytest.mark.parametrize("kind, args, length_s, reason", [
    ("overtension", (4, 80.0), 5.0, "tendon 4 at"),
    ("stale", (), 5.0, "stale"),
    ("freeze", (), 5.0, "sequence number stuck"),
    ("camera", ("cam_xz",), 5.0, "camera tip invalid"),
])
def test_a_fault_trips_with_its_reason_and_the_torque_goes_off(emulator, tmp_path, kind, args, length_s, reason):
    emu = emulator()
    code, summary, stderr = run_with_fault(emu, tmp_path / "run", kind, args, length_s, "--duration", "20")
    assert code == 3, stderr[-3000:]
    assert summary["status"].startswith("tripped") and reason in summary["status"], summary["status"]
    assert summary["trips"] and reason in summary["trips"][0]["reason"]
    assert not any(torque_enabled(emu))


def test_dropped_and_corrupted_packets_are_retried_and_the_run_goes_on(emulator, tmp_path):
    emu = emulator()
    out = tmp_path / "run"
    proc = start_run(emu, out, "--trajectory", "eq17", "--controller", "fixed", "--preroll-s", "1", "--duration", "3")
    wait_for_phase(proc, out / "log.csv", "track")
    now = emu.body.twin.time_s
    emu.faults += [Fault("drop", (0.03,), now, float("inf")), Fault("corrupt", (0.03,), now, float("inf"))]
    code, summary, stderr = finish(proc, out)
    assert code == 0, stderr[-3000:]
    assert summary["status"] == "done"
    c = emu.bus.counters()
    assert c.dropped > 0 and c.corrupted > 0
    assert not any(torque_enabled(emu))


def test_a_silent_bus_trips_on_the_error_threshold_and_still_ends_torque_off(emulator, tmp_path):
    emu = emulator()
    code, summary, stderr = run_with_fault(emu, tmp_path / "run", "drop", (1.0,), 3.0, "--duration", "20")
    assert code == 3, stderr[-3000:]
    assert summary["status"].startswith("tripped") and "consecutive failures" in summary["status"]
    assert summary["trips"] and "consecutive failures" in summary["trips"][0]["reason"]
    # the torque-off broadcast needs no answer: the servos are off even though none replied
    assert not any(torque_enabled(emu))


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_ends_the_run_with_the_torque_off(emulator, tmp_path, sig):
    emu = emulator()
    out = tmp_path / "run"
    proc = start_run(emu, out, "--controller", "fixed", "--duration", "30")
    wait_for_phase(proc, out / "log.csv", "pretension")
    time.sleep(1.0)
    assert any(torque_enabled(emu))
    proc.send_signal(sig)
    code, summary, _ = finish(proc, out, 60)
    assert code == 130 and summary["status"] == f"interrupted (signal {sig.name})", summary["status"]
    assert summary["cycles"] > 0 and "overruns" in summary
    assert not any(torque_enabled(emu))


def test_estop_turns_every_servo_off(emulator):
    emu = emulator()
    with emu.lock:
        for s in emu.servos:
            s.set("torque_enable", 1)
    assert all(torque_enabled(emu))
    proc = subprocess.run([sys.executable, "-m", "hardware.run", "--port", emu.info["port"], "--estop"], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert not any(torque_enabled(emu))


def test_bad_faults_and_a_missing_rig_are_refused():
    for spec, message in [("drop:2@1", "bad argument"), ("melt@1", "unknown kind"), ("stale", "@START"),
                          ("overtension:9:5@1", "bad argument"), ("camera:cam_zz@0-1", "bad argument"),
                          ("drop:0.1@3-1", "START < END")]:
        with pytest.raises(ValueError, match=message):
            Fault.parse(spec)
    proc = subprocess.run([sys.executable, "-m", "hardware.run", "--port", "/dev/null", "--rig", "/nonexistent.toml"],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0 and "does not exist" in proc.stderr


def test_step_windings_in_closed_form():
    from hardware.run import GOLDEN_ANGLE_RAD, step_windings

    phase = 2 * np.pi * np.array([0, 1, 2, 0, 1, 2]) / 3
    for tau, j in [(0.0, 0), (0.79, 0), (0.8, 1), (2.5, 3), (3.2, 4)]:
        a = 0.3 if j % 2 == 0 else 0.15
        w = step_windings(tau, 0.3, 0.8, phase)
        np.testing.assert_allclose(w, a * (1 + np.sin(j * GOLDEN_ANGLE_RAD - phase)), atol=1e-12)
        assert np.all(w >= 0) and np.isclose(w[:3].sum(), 3 * a)  # taut; a bend, no net shortening
    # the bend direction moves by the golden angle from hold to hold
    d = [np.angle(np.sum(step_windings(0.8 * j, 0.3, 0.8, phase)[:3] * np.exp(1j * phase[:3]))) for j in (0, 2)]
    assert np.isclose(np.angle(np.exp(1j * (d[1] - d[0]))), np.angle(np.exp(2j * GOLDEN_ANGLE_RAD)), atol=1e-9)


def test_step_inputs_follow_the_pretension_and_are_logged(emulator, tmp_path):
    from hardware.run import step_windings

    emu = emulator()
    code, summary, stderr = run_controller(emu, tmp_path, "--steps", "3,0.3,4")
    assert code == 0 and summary["status"] == "done" and summary["steps"] == [0.003, 0.3, 4], stderr
    assert not any(torque_enabled(emu))
    log = load_log(tmp_path / "log.csv")
    phase = np.array(log["phase"])
    steps = np.flatnonzero(phase == "steps")
    assert len(steps) >= 4 * 0.3 / 0.01 - 2 and np.all(phase[:steps[0]] == "pretension")
    servos = RigConfig.load().servos
    last = steps[0] - 1  # the last pretension cycle: its time starts the steps, its positions are the base
    t0 = float(log["t_s"][last])
    base = servos.winding_rad([log[f"pos{i}"][last] for i in range(1, 7)])
    ph = 2 * np.pi * np.array([0, 1, 2, 0, 1, 2]) / 3
    for k in steps:
        tau = float(log["t_s"][k]) - t0
        if abs(tau / 0.3 - round(tau / 0.3)) < 1e-4:
            continue  # on a hold's boundary the logged time's rounding may pick either hold
        w = step_windings(tau, 0.003 / servos.pulley_radius_m, 0.3, ph)
        assert [int(log[f"goal{i}"][k]) for i in range(1, 7)] == servos.ticks(base + w).tolist(), k
    assert "tdcr-twin identify" in stderr
