"""Runs of ``python -m hardware.run`` against the emulator, shared by the tests of hardware.run
(``tests/hardware/test_run.py``, ``test_run_status.py``) and of the sim-to-real tools that record
on the emulator (``tests/sim2real/test_kinematics.py``); the ``emulator`` fixture is in this
folder's conftest."""

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
TIME_SCALE = 2.0  # the emulator and the controller share two cores with the test runner


def start_run(emu, out: Path, *args) -> subprocess.Popen:
    """``python -m hardware.run --emulator`` against ``emu`` in its own process: the port, the
    cameras and the time scale from its emulator.json."""
    cmd = [sys.executable, "-m", "hardware.run", "--emulator", emu.info["out"], "--out", str(out), "--no-progress",
           *args]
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


# A run that trips although the test provoked nothing (no fault yet, or none of its kind) was
# starved by a loaded machine: an answer past the SDK's 34 ms (wall) timeout, a late sample or
# frame. So was a run that ends "done with problems" for more than 5 % late cycles (its log is
# not to be trusted, hardware.run's own verdict). Both are hardware.run's right reactions (the
# fault tests below and tests/hardware/test_run_status.py judge them), but the run did not get to what
# the test is about. It is tried again on a fresh emulator that runs slower than real time by
# the next of ATTEMPT_TIME_SCALES (the emulator and the controller then get 2x, 4x the wall time
# per robot second: what --time-scale is for), in a fresh folder; the last attempt is judged as
# it is. Everything is judged on the robot's (board) clock, the same at any time scale. A trip
# that the test's own mechanism causes repeats every time, so retrying hides no bug that is not
# flaky; the faults provoked here trip a quiet machine's run with a probability of about 1e-10
# per cycle (test_dropped_and_corrupted_packets_are_retried_and_the_run_goes_on).
ATTEMPT_TIME_SCALES = (TIME_SCALE, 2 * TIME_SCALE, 4 * TIME_SCALE, 4 * TIME_SCALE)
RUN_ATTEMPTS = len(ATTEMPT_TIME_SCALES)
RUN_TIMEOUT_S = 120.0  # robot seconds a run may take before it counts as hung (the longest here: about 25)


def starved(summary: dict, expected_trip: str | None = None, late: bool = True) -> bool:
    """A run the loaded machine kept from its subject (see RUN_ATTEMPTS); ``late``: also one
    with too many late cycles."""
    status = summary["status"]
    if status.startswith("tripped"):
        return expected_trip is None or expected_trip not in status
    return late and "late_cycles" in summary.get("problems", [])


def torque_enabled(emu) -> list[bool]:
    with emu.lock:
        return [s.torque_enabled() for s in emu.servos]
