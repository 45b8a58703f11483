"""Exit status 4 of ``python -m hardware.run`` ("done with problems": a run that reached its
end but whose log is not to be trusted) and the emulator's faults on the run's clock.

Each status is provoked on the real code path (the controller in its own process on the
emulator's pseudo-terminal) by a mechanism that does not depend on how fast this computer
is: an answer latency that makes every cycle after an outer one late, a pre-roll shorter
than the 0.5 s the tip must stay at the path's start, an over-tension pulse past a low soft
limit. Timing is judged on the board's clock and the phases reached, never on wall time, and
the emulator runs at a quarter of real time so that its threads keep up on a loaded machine."""

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hardware.bus.servos import BusError, ServoBus
from tdcr_twin.rig.config import RigConfig
from hardware.emulator import Emulator, Fault
from hardware.emulator.physics import EmulatorConfig
from hardware.log import load_log
from hardware.run import (MAX_LATE_FRACTION, MAX_TENSION_OUT_FRACTION, build_parser, run_problems,
                          tension_tolerance_n)
from tests.hardware.emulated_runs import ROOT, finish, start_run, torque_enabled


TIME_SCALE = 4.0  # wall seconds per robot second, of the emulator and the run


def run_controller(emu, out: Path, *args):
    """(exit status, summary.json, stderr) of a run, tried again (four times at most) when it
    tripped: nothing here provokes a trip, so one means that the loaded machine starved the
    emulator's threads (an answer past the host's timeout, a late sample or frame: the safety
    layer's right reaction, tested in tests/hardware/test_run.py) and the run under test did not happen.
    The faults, on the run's clock, start again with the next run."""
    for _ in range(5):
        code, summary, stderr = finish(start_run(emu, out, *args), out)
        if not summary["status"].startswith("tripped"):
            break
    return code, summary, stderr


def last_line(stderr: str) -> str:
    return stderr.strip().splitlines()[-1]


# --- the checks on synthetic logs ------------------------------------------------------------
def synthetic_log(phases: list[str], overrun=None, tensions=None) -> dict:
    n = len(phases)
    log = {"phase": list(phases), "t_s": 0.01 * np.arange(n),
           "overrun": np.zeros(n) if overrun is None else np.asarray(overrun, float)}
    T = np.full((n, 6), 5.0) if tensions is None else np.asarray(tensions, float)
    for i in range(6):
        log[f"T{i + 1}_n"] = T[:, i]
    return log


def test_late_cycles_count_in_the_measured_phases_against_the_threshold():
    cfg = RigConfig.load()
    phases = ["pretension"] * 50 + ["steps"] * 200
    late = np.r_[np.ones(50), np.zeros(200)]  # a late pretension does not count
    late[50:50 + int(MAX_LATE_FRACTION * 200)] = 1  # exactly the threshold: allowed
    problems, checks = run_problems(synthetic_log(phases, late), cfg, tracking=False)
    assert problems == {} and checks["late_cycles"] == 10 and checks["measured_cycles"] == 200
    late[60] = 1
    problems, checks = run_problems(synthetic_log(phases, late), cfg, tracking=False)
    assert list(problems) == ["late_cycles"] and "11 of the 200 cycles (5.5 %) of the steps phase" in \
        problems["late_cycles"]
    assert run_problems(synthetic_log(phases, late), cfg, tracking=False, max_late_fraction=0.06)[0] == {}


def test_tensions_count_beyond_the_loops_resolution_and_only_when_tracking():
    cfg = RigConfig.load()
    lo, hi, tol = cfg.safety.min_pretension_n, cfg.safety.soft_limit_n, tension_tolerance_n(cfg)
    # two servo ticks' worth of tension (k r / ticks per rad), larger than 0.3 N and 30 % of the floor here
    assert np.isclose(tol, 2 * 3000.0 * 0.015 * (300 * np.pi / 180) / 1023)
    phases = ["preroll"] * 100 + ["track"] * 400
    T = np.full((500, 6), 5.0)
    T[:100, 0] = 0.0  # the pre-roll does not count
    T[100:, 1] = lo - 0.9 * tol  # the lowest tendon dithering at the floor: within the resolution
    T[100:104, 2] = hi + 2.0  # 1 % of the track cycles past the soft limit: a transient
    problems, checks = run_problems(synthetic_log(phases, tensions=T), cfg, tracking=True, preroll_converged=True)
    assert problems == {} and checks["tension_out_fraction"] == 0.01
    T[104, 2] = lo - 1.1 * tol
    problems, _ = run_problems(synthetic_log(phases, tensions=T), cfg, tracking=True, preroll_converged=True)
    assert list(problems) == ["tensions_out_of_limits"]
    assert f"outside {lo:g}-{hi:g} N by more than {tol:.2f} N in 1.2 % of the track cycles" in \
        problems["tensions_out_of_limits"]
    assert MAX_TENSION_OUT_FRACTION == 0.01
    # an excitation run (tension loop off) is judged on its late cycles only
    exc = synthetic_log(["harmonic"] * 500, tensions=T)
    assert run_problems(exc, cfg, tracking=False, preroll_converged=False)[0] == {}
    problems, _ = run_problems(synthetic_log(phases), cfg, tracking=True, preroll_converged=False, preroll_s=8.0)
    assert list(problems) == ["preroll_timed_out"] and "timed out after 8.0 s" in problems["preroll_timed_out"]


def test_help_lists_every_exit_status_and_bad_options_are_status_2():
    text = build_parser().format_help()
    for code, word in [(0, "done"), (4, "done with problems"), (3, "tripped"), (130, "interrupted"), (1, "error"),
                       (2, "bad input")]:
        assert f"  {code:<4} {word}" in text, code
    for name in ("late_cycles", "preroll_timed_out", "tensions_out_of_limits", "--max-late-fraction"):
        assert name in text
    for bad in (["--max-late-fraction", "1.5"], ["--time-scale", "0", "--cameras", "a,b", "--camera-models", "a,b"],
                []):
        proc = subprocess.run([sys.executable, "-m", "hardware.run", "--port", "/dev/null", *bad], cwd=ROOT,
                              capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2, (bad, proc.stderr)


def test_fault_specs_are_on_the_runs_clock_and_latency_parses():
    f = Fault.parse("latency:12.5@1-2")
    assert (f.kind, f.args, f.start_s, f.end_s, f.clock) == ("latency", (12.5,), 1.0, 2.0, "run")
    assert Fault("stale", (), 1.0, 2.0).clock == "emulator"  # the twin's time, for a fault injected "now"
    for spec, message in [("latency:-1@0", "bad argument"), ("latency@0", "takes 1 argument")]:
        with pytest.raises(ValueError, match=message):
            Fault.parse(spec)
    with pytest.raises(ValueError, match="clock"):
        Fault("stale", (), 0.0, 1.0, clock="wall")


# --- the run's clock of the faults -----------------------------------------------------------
def test_faults_count_from_each_runs_torque_on_not_from_the_emulators_start(tmp_path):
    rig = RigConfig.load()
    with Emulator(rig, EmulatorConfig.load(time_scale=2.0), faults=["stale@0.3"], cameras=False,
                  out=tmp_path) as emu:
        port = emu.start()["port"]

        def wait_sim(seconds):  # of simulated time: the physics has stepped past what came before
            t = emu.body.twin.time_s
            while emu.body.twin.time_s < t + seconds:
                time.sleep(0.005)

        def torque(on: bool):  # the registers a torque-enable write sets (the bus is tested elsewhere)
            with emu.lock:
                for sv in emu.servos:
                    sv.set("torque_enable", int(on))

        while emu.body.twin.time_s < 1.0:  # well past the fault's 0.3 s on the emulator's clock
            time.sleep(0.05)
        assert emu.body.run_time_s is None and not emu.board.stale  # no run yet: no fault
        bus = ServoBus(port, baud=rig.baud, servo_ids=rig.servos.ids)
        bus.open()
        starts = []
        try:
            for _ in range(2):  # the second run starts the clock again
                try:  # a run opens the port with PINGs: the last run's faults end
                    bus.ping(rig.servos.ids[0])
                except BusError:  # a loaded machine answered too late for the host; the PING arrived
                    pass
                while emu.body.run_start_s is not None:
                    time.sleep(0.005)
                wait_sim(0.02)
                assert not emu.board.stale
                torque(True)
                while emu.body.run_start_s is None:
                    time.sleep(0.005)
                starts.append(emu.body.run_start_s)
                while emu.body.run_time_s < 0.05:  # the step that saw the torque has applied the faults
                    time.sleep(0.005)
                while emu.body.run_time_s < 0.25:
                    assert not emu.board.stale, emu.body.run_time_s
                    time.sleep(0.01)
                while emu.body.run_time_s < 0.35:
                    time.sleep(0.01)
                assert emu.board.stale
                torque(False)  # the fault goes on past the run's torque-off, to the next PING
                wait_sim(0.02)
                assert emu.board.stale and emu.body.run_time_s > 0.35
        finally:
            bus.close()
        assert 1.0 < starts[0] < starts[1]  # both long after the emulator's start


# --- exit status 4 on the emulator -----------------------------------------------------------
def test_late_cycles_end_a_steps_run_with_status_4(emulator, tmp_path):
    # 15 ms more on every answer (a USB adapter's latency timer, still inside the host's 34 ms
    # timeout): an outer cycle's six servo reads and board read take 105 ms of wall time or
    # more, so the cycle after every outer one starts more than a (40 ms) period late: at
    # least 1 in 5, on any computer
    emu = emulator(faults=["latency:15@0"])
    code, summary, stderr = run_controller(emu, tmp_path, "--steps", "3,0.3,3")
    assert code == 4, stderr[-3000:]
    assert summary["problems"] == ["late_cycles"]
    assert summary["status"].startswith("done with problems: ") and "of the steps phase started late" in \
        summary["status"]
    assert summary["checks"]["late_fraction"] > 0.15 and summary["checks"]["max_late_fraction"] == MAX_LATE_FRACTION
    assert last_line(stderr).startswith("run done with problems: ") and "torque off confirmed" in last_line(stderr)
    log = load_log(tmp_path / "log.csv")
    steps = np.array(log["phase"]) == "steps"
    assert log["t_s"][steps][-1] - log["t_s"][steps][0] >= 0.85  # the steps ran to their end
    assert np.mean(log["overrun"][steps]) == pytest.approx(summary["checks"]["late_fraction"])
    assert not any(torque_enabled(emu))


def test_a_preroll_that_times_out_ends_a_tracking_run_with_status_4(emulator, tmp_path):
    emu = emulator()
    # the tip must stay within 3 mm of the path's start for 0.5 s: a 0.4 s pre-roll cannot
    code, summary, stderr = run_controller(emu, tmp_path, "--trajectory", "eq17", "--controller", "fixed",
                                           "--preroll-s", "0.4", "--duration", "1")
    assert code == 4, stderr[-3000:]
    assert "preroll_timed_out" in summary["problems"] and summary["preroll_converged"] is False
    assert "the pre-roll timed out after " in summary["status"] and summary["status"].startswith("done with")
    assert last_line(stderr).startswith("run done with problems: ")
    log = load_log(tmp_path / "log.csv")
    phase = np.array(log["phase"])
    pre, track = log["t_s"][phase == "preroll"], log["t_s"][phase == "track"]
    assert 0.4 <= summary["preroll_s"] < 0.7 and pre[-1] - pre[0] < 0.7  # 0.4 s, and at most a late cycle more
    assert track[-1] - track[0] >= 0.95
    assert not any(torque_enabled(emu))


def test_tensions_past_the_soft_limit_give_status_4_at_the_faults_time_on_the_runs_clock(emulator, tmp_path):
    rig = tmp_path / "rig.toml"  # a first run's low soft limit (README), the trip limit as shipped
    text = (ROOT / "configs" / "rig.toml").read_text()
    assert "soft_limit_n = 40.0" in text
    rig.write_text(text.replace("soft_limit_n = 40.0", "soft_limit_n = 10.0"))
    # 20 N more in tendon 1 for 0.3 s, three times: past 10 N when it comes (until the PI
    # unwinds), slack when it goes; the pretension (0.25 s here, seconds on a loaded machine)
    # and the 0.4 s pre-roll are over before one of them at least, inside the 3 s of tracking
    pulses_s = (2.0, 3.5, 5.0)
    emu = emulator(faults=[f"overtension:1:20@{a}-{a + 0.3}" for a in pulses_s])
    while emu.body.twin.time_s < 1.5:  # the emulator started long before the run
        time.sleep(0.05)
    out = tmp_path / "run"
    code, summary, stderr = run_controller(emu, out, "--trajectory", "eq17", "--controller", "fixed",
                                           "--preroll-s", "0.4", "--duration", "3", "--rig", str(rig))
    assert code == 4, stderr[-3000:]
    assert "tensions_out_of_limits" in summary["problems"], summary["status"]
    assert "outside 1-10 N by more than 0.46 N" in summary["status"]
    assert summary["checks"]["tension_out_fraction"] > 3 * MAX_TENSION_OUT_FRACTION
    assert not any(torque_enabled(emu))
    # every pulse arrived at its time into the run on the board's clock (the log's t_s), not
    # after the emulator's start, which was more than 1.5 s before the run's
    assert emu.body.run_start_s > 1.5
    log = load_log(out / "log.csv")
    t, T1, phase = log["t_s"], log["T1_n"], np.array(log["phase"])
    high = T1 > 14.0  # a pulse's first sample: the loop holds tendon 1 at 10.46 N at most
    assert not np.any(high[t < pulses_s[0] - 0.05])
    in_track = 0
    for a in (a for a in pulses_s if a < t[-1] - 0.1):
        first = int(np.flatnonzero(high & (t >= a - 0.05))[0])
        assert a - 0.05 <= t[first] and t[first - 1] < a + 0.05, (a, t[first - 1], t[first])
        in_track += phase[first] == "track"
    assert in_track >= 1
