"""End to end on the emulator: ``python -m hardware.run`` (a separate process, as on the robot)
drives the emulated arm through the pseudo-terminal and the MJPEG cameras; each injected
fault gives its documented reaction, and every run, tripped or not, ends with the torque off
as the emulated servos' torque-enable registers show."""

import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tdcr_twin.rig.config import RigConfig
from hardware.emulator import Fault
from hardware.log import load_log
from tests.hardware.emulated_runs import (ATTEMPT_TIME_SCALES, RUN_ATTEMPTS, RUN_TIMEOUT_S, ROOT, finish, start_run,
                                          starved, torque_enabled)


class NotReached(AssertionError):
    """The run ended before the phase a test waits for."""


def attempts(start, out: Path, go, expected_trip: str | None = None, late: bool = True):
    """``go(emu)`` -> (exit status, summary, stderr) on an emulator from ``start`` (the fixture),
    tried again (see ATTEMPT_TIME_SCALES) while the run was ``starved`` or ended before the phase
    ``go`` waits for (NotReached): (exit status, summary, stderr, the emulator of the last
    attempt). Every attempt's outcome is printed (pytest shows it with a failure)."""
    emu = None
    for attempt, scale in enumerate(ATTEMPT_TIME_SCALES, 1):
        if emu is None or emu.info["time_scale"] != scale:
            if emu is not None:
                emu.stop()
            emu = start(time_scale=scale)
        else:
            emu.faults.clear()  # the faults the last attempt injected
        shutil.rmtree(out, ignore_errors=True)
        try:
            code, summary, stderr = go(emu)
        except NotReached as exc:
            print(f"attempt {attempt} (time scale {scale:g}): the run ended before the phase waited for; "
                  f"{last_line(exc)}")
            if attempt == RUN_ATTEMPTS:
                raise
            continue
        print(f"attempt {attempt} (time scale {scale:g}): exit {code}, {summary['status']}")
        if attempt == RUN_ATTEMPTS or not starved(summary, expected_trip, late):
            return code, summary, stderr, emu


def last_line(exc: Exception) -> str:
    """The last line of the run's standard error in a NotReached (its status line)."""
    return str(exc).strip().splitlines()[-1]


def finish_run(emu, proc: subprocess.Popen, out: Path) -> tuple[int, dict, str]:
    """``finish`` with a timeout of RUN_TIMEOUT_S robot seconds at the emulator's time scale."""
    return finish(proc, out, RUN_TIMEOUT_S * emu.info["time_scale"])


def run_controller(start, out: Path, *args):
    """A run without faults: (exit status, summary.json, standard error, emulator); any trip is
    the loaded machine's and the run is tried again (``attempts``)."""
    return attempts(start, out, lambda emu: finish_run(emu, start_run(emu, out, *args), out))


def test_follows_a_shortened_eq17_circle_with_camera_feedback_and_ends_torque_off(emulator, tmp_path):
    # the pre-roll ends once the tip has stayed within 3 mm of the path's start for 0.5 s (here
    # after 7.9-10.2 s of robot time on a quiet machine, measured; a fresh-clone CI run on a
    # quiet machine once ran out of 15 s); one that runs out is a problem (exit 4)
    # the paper law's fixed gains: a 50 ms loop, one period per camera frame (the drl controller's
    # actors run the installed 10 ms loop now, as the default controller, the next test)
    code, summary, stderr, emu = run_controller(emulator, tmp_path / "run", "--trajectory", "eq17", "--controller",
                                                "fixed", "--law", "paper", "--duration", "3", "--preroll-s", "30")
    assert code == 0, stderr[-3000:]
    assert summary["status"] == "done" and summary["torque_off_confirmed"] is True
    assert not any(torque_enabled(emu))
    log = load_log(tmp_path / "run" / "log.csv")
    phase = np.array(log["phase"])
    track = phase == "track"
    t_track = log["t_s"][track]
    # the phases in order, the track phase to the end of the log
    first = int(np.argmax(track))
    assert set(phase[:first]) == {"pretension", "preroll"} and phase[first - 1] == "preroll" and np.all(track[first:])
    # 3 s of board time (not a number of cycles: a loaded machine's late cycles span more than a
    # period each): the phase cycles while t - t_0 < 3 s, t_0 the last pre-roll cycle's time, so
    # its last cycle is the first at or past 3 s; the logged times' rounding (6 significant
    # digits) within one unit of the 6th digit
    tau = t_track - log["t_s"][first - 1]
    eps = 10.0 ** (np.floor(np.log10(t_track[-1])) - 5)
    assert tau[-1] >= 3.0 - eps and np.all(tau[:-1] < 3.0 + eps), tau[-3:]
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


def test_the_default_controller_acts_every_inner_period_on_the_newest_frame(emulator, tmp_path):
    """`long`'s default (the compliance law at 10 ms, the rig's inner period) is faster than the
    20 fps cameras: it acts every period on the newest frame and its age (its tip prediction),
    its desired tensions change between frames too, the log's tip is the new frames' only, and
    the pre-roll (judged on new frames) converges."""
    from tdcr_twin.control.baselines import make_controller

    assert make_controller("fixed", "long", "twin")[1].dt_s == RigConfig.load().inner.period_s
    code, summary, stderr, emu = run_controller(emulator, tmp_path / "run", "--trajectory", "eq17", "--controller",
                                                "fixed", "--duration", "2", "--preroll-s", "30")
    assert code == 0, stderr[-3000:]
    assert summary["preroll_converged"] is True
    log = load_log(tmp_path / "run" / "log.csv")
    track = np.array(log["phase"]) == "track"
    new = log["tip_valid"][track] == 1
    assert 0.1 < np.mean(new) < 0.45  # about one cycle in five has a new frame
    assert np.all(np.isnan(log["tip_x_m"][track][~new])) and np.all(np.isfinite(log["tip_x_m"][track][new]))
    desired = np.column_stack([log[f"Td{i}_n"][track] for i in range(1, 7)])
    changed = np.any(np.abs(np.diff(desired, axis=0)) > 1e-9, axis=1)
    assert np.mean(changed[~new[1:]]) > 0.8  # the MTJ ran on the cycles between frames


def test_the_online_jacobian_peer_runs_the_rig_from_the_camera_tip(emulator, tmp_path):
    """The model-less peer through the cascade: its own law in the summary, the pre-roll
    converged on the camera's tip alone, done with the torque off."""
    code, summary, stderr, emu = run_controller(emulator, tmp_path / "run", "--trajectory", "eq17", "--controller",
                                                "online-jacobian", "--duration", "2", "--preroll-s", "30")
    assert code == 0, stderr[-3000:]
    assert summary["status"] == "done" and summary["law"] == "online-jacobian"
    assert summary["preroll_converged"] is True and summary["torque_off_confirmed"] is True
    assert not any(torque_enabled(emu))


def wait_for_phase(proc: subprocess.Popen, log_path: Path, phase: str, timeout_s: float = 120.0) -> None:
    """Until the run's log reaches ``phase``; NotReached if the run ended first. ``timeout_s`` of
    wall time only bounds a hung run, no judgment of speed: the phases waited for start within
    about 3 s of robot time (pretension, a 1 s pre-roll), 24 s of wall time at the slowest of
    ATTEMPT_TIME_SCALES."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end and proc.poll() is None:
        if log_path.exists() and f",{phase}," in log_path.read_text():
            return
        time.sleep(0.2)
    if proc.poll() is None:
        proc.kill()
    _, stderr = proc.communicate(timeout=30)
    raise NotReached(f"the run never reached {phase}: {stderr[-3000:]}")


def run_with_fault(start, out: Path, kind: str, args: tuple, length_s: float, *extra, expected_trip: str):
    """Start a run on fixed gains, inject the fault once it tracks; (status, summary, stderr,
    emulator). A run that trips before, or for another reason than ``expected_trip``, is tried
    again (``attempts``)."""

    def go(emu):
        proc = start_run(emu, out, "--trajectory", "eq17", "--controller", "fixed", "--preroll-s", "1", *extra)
        wait_for_phase(proc, out / "log.csv", "track")
        now = emu.body.twin.time_s
        emu.faults.append(Fault(kind, args, now, now + length_s))
        return finish_run(emu, proc, out)

    return attempts(start, out, go, expected_trip)


@pytest.mark.parametrize("kind, args, length_s, reason", [
    ("overtension", (4, 80.0), 5.0, "tendon 4 at"),
    ("stale", (), 5.0, "stale"),
    ("freeze", (), 5.0, "sequence number stuck"),
    ("camera", ("cam_xz",), 5.0, "camera tip invalid"),
])
def test_a_fault_trips_with_its_reason_and_the_torque_goes_off(emulator, tmp_path, kind, args, length_s, reason):
    code, summary, stderr, emu = run_with_fault(emulator, tmp_path / "run", kind, args, length_s, "--duration", "20",
                                                expected_trip=reason)
    assert code == 3, stderr[-3000:]
    assert summary["status"].startswith("tripped") and reason in summary["status"], summary["status"]
    assert summary["trips"] and reason in summary["trips"][0]["reason"]
    assert not any(torque_enabled(emu))


def test_dropped_and_corrupted_packets_are_retried_and_the_run_goes_on(emulator, tmp_path):
    out = tmp_path / "run"

    def go(emu):
        proc = start_run(emu, out, "--trajectory", "eq17", "--controller", "fixed", "--preroll-s", "1",
                         "--duration", "3")
        wait_for_phase(proc, out / "log.csv", "track")
        now = emu.body.twin.time_s
        emu.faults.extend([Fault("drop", (0.03,), now, float("inf")), Fault("corrupt", (0.03,), now, float("inf"))])
        return finish_run(emu, proc, out)

    # A read fails when both its attempts fail (0.06^2 = 0.4 %), the run trips after more than
    # 3 failed reads in a row: about 1e-10 per cycle from these faults. A trip is the machine's.
    code, summary, stderr, emu = attempts(emulator, out, go, late=False)
    # the run goes on to its end: done, or done with problems (exit 4) that judge its log, not
    # the bus (here the 1 s pre-roll, too short to converge: preroll_timed_out)
    assert code in (0, 4) and summary["status"].startswith("done"), stderr[-3000:]
    assert not summary["trips"]
    c = emu.bus.counters()
    assert c.dropped > 0 and c.corrupted > 0
    assert not any(torque_enabled(emu))


def test_a_silent_bus_trips_on_the_error_threshold_and_still_ends_torque_off(emulator, tmp_path):
    code, summary, stderr, emu = run_with_fault(emulator, tmp_path / "run", "drop", (1.0,), 3.0, "--duration", "20",
                                                expected_trip="consecutive failures")
    assert code == 3, stderr[-3000:]
    assert summary["status"].startswith("tripped") and "consecutive failures" in summary["status"]
    assert summary["trips"] and "consecutive failures" in summary["trips"][0]["reason"]
    # the torque-off broadcast needs no answer: the servos are off even though none replied
    assert not any(torque_enabled(emu))


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_ends_the_run_with_the_torque_off(emulator, tmp_path, sig):
    out = tmp_path / "run"
    powered = []

    def go(emu):
        proc = start_run(emu, out, "--controller", "fixed", "--duration", "30")
        wait_for_phase(proc, out / "log.csv", "pretension")
        time.sleep(1.0)
        powered.append(any(torque_enabled(emu)))
        proc.send_signal(sig)
        return finish(proc, out, 60)

    code, summary, _, emu = attempts(emulator, out, go)  # a trip before the signal: the machine's
    assert powered[-1]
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
    # the shipped DRL actors set the compliance law's gains: refused with the paper law, before any port opens
    proc = subprocess.run([sys.executable, "-m", "hardware.run", "--port", "/dev/null", "--cameras", "0,1",
                           "--camera-models", "a.json,b.json", "--controller", "drl", "--law", "paper"],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "sets the compliance law's gains" in proc.stderr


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

    out = tmp_path / "run"
    code, summary, stderr, emu = run_controller(emulator, out, "--steps", "3,0.3,4")
    assert code == 0 and summary["status"] == "done" and summary["steps"] == [0.003, 0.3, 4], stderr
    assert not any(torque_enabled(emu))
    log = load_log(out / "log.csv")
    phase = np.array(log["phase"])
    steps = np.flatnonzero(phase == "steps")
    # the phases in order: pretension, then the steps to the end of the log
    assert steps.size and np.all(phase[:steps[0]] == "pretension")
    assert np.array_equal(steps, np.arange(steps[0], len(phase)))
    servos = RigConfig.load().servos
    last = steps[0] - 1  # the last pretension cycle: its time starts the steps, its positions are the base
    t0 = float(log["t_s"][last])
    # Judged on board time, as the phase runs (CascadeRun._drive: cycles while tau < count * hold),
    # not on its number of cycles: a cycle that starts more than a period late resets the cycle's
    # deadline (CascadeRun.wait), so the board clock advances by more than a period in it, and a
    # busy computer logs fewer cycles (measured: 93 to 117 where 120 periods fit).
    tau_all = log["t_s"][steps] - t0
    hold_s, count = 0.3, 4
    # t_s is logged to 6 significant digits: each time within half a unit of its 6th digit, a
    # difference of two within one unit of the larger one's
    eps = 10.0 ** (np.floor(np.log10(log["t_s"][-1])) - 5)
    # the last cycle is the first at or past count * hold, all before it inside: the phase spans
    # count * hold of board time, and overshoots it by less than its last cycle's step
    assert tau_all[-1] >= count * hold_s - eps and np.all(tau_all[:-1] < count * hold_s + eps), tau_all[-3:]
    # every hold logged (what tdcr-twin identify needs): a hold is 0.3 s of board time (30
    # periods, 0.6 s of wall time or more), so a hold without a cycle would take one cycle late by
    # more than that; on a loaded 2-core machine the longest cycle of this phase was 2.5 to 5
    # periods (measured, the same machine running two more busy processes besides the tests)
    for j in range(count):
        assert np.any((tau_all > j * hold_s + eps) & (tau_all < (j + 1) * hold_s - eps)), (j, np.diff(tau_all).max())
    base = servos.winding_rad([log[f"pos{i}"][last] for i in range(1, 7)])
    ph = 2 * np.pi * np.array([0, 1, 2, 0, 1, 2]) / 3
    for k in steps:
        tau = float(log["t_s"][k]) - t0
        if abs(tau / 0.3 - round(tau / 0.3)) < 1e-4:
            continue  # on a hold's boundary the logged time's rounding may pick either hold
        w = step_windings(tau, 0.003 / servos.pulley_radius_m, 0.3, ph)
        assert [int(log[f"goal{i}"][k]) for i in range(1, 7)] == servos.ticks(base + w).tolist(), k
    assert "tdcr-twin identify" in stderr
