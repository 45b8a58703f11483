"""results.md of ``python -m hardware.run``: its verdict names hardware.run and its exit
status, and lists every problem of its summary.json (the log's checks and the tracking
verdict), from a real log file through the run's own judging and writing (``judge``,
``write_tracking_results``), without the rig."""

import numpy as np
import pytest

from tdcr_twin.rig.config import RigConfig
from hardware.log import CycleLog, load_log, named
from hardware.run import (EXIT_DONE, EXIT_PROBLEMS, EXIT_TRIPPED, MAX_LATE_FRACTION, judge, results_verdict,
                          write_tracking_results)


def write_log(path, *, track_cycles=300, late_every=None, tip_error_m=0.001):
    """A tracking run's log: 50 pretension and 100 pre-roll cycles, then ``track_cycles``
    along a 10 mm circle with the camera tip ``tip_error_m`` off in x, tensions at 5 N;
    every ``late_every``-th track cycle started late."""
    log = CycleLog(path)
    phases = ["pretension"] * 50 + ["preroll"] * 100 + ["track"] * track_cycles
    for k, phase in enumerate(phases):
        t = 0.01 * k
        ref = np.array([0.01 * np.cos(t), 0.01 * np.sin(t), 0.4])
        tip = ref + [tip_error_m, 0.0, 0.0]
        late = phase == "track" and late_every is not None and k % late_every == 0
        log.write(wall_s=t, t_s=t, phase=phase, cycle=k, tip_valid=1, reprojection_px=0.5, tip_age_s=0.02,
                  sequence=k, overrun=int(late), flags="overrun" if late else "",
                  **named("ref", ref), **named("tip", tip), **named("gains", np.ones(9)),
                  **named("desired", np.full(6, 5.0)), **named("tensions", np.full(6, 5.0)),
                  **named("goals", np.full(6, 500), int), **named("positions", np.full(6, 500), int),
                  **named("lengths", np.full(6, 0.4)))
    log.close()
    return load_log(path)


def results(tmp_path, cycles, *, info, status="done", code=EXIT_DONE):
    verdict = judge(cycles, RigConfig.load(), tracking=True, info=info, status=status, code=code)
    write_tracking_results(verdict, tmp_path, title="fixed on the rig (eq17)")
    text = (tmp_path / "results.md").read_text()
    return verdict, text[text.index("Verdict:"):]


def test_results_md_lists_every_problem_of_the_summary_with_hardware_runs_exit_status(tmp_path):
    # one track cycle in 5 late (20 %, above 5 %) and a pre-roll that ran out: both problems of
    # the log's checks, neither one of tdcr-twin track's
    cycles = write_log(tmp_path / "log.csv", late_every=5)
    verdict, text = results(tmp_path, cycles, info={"preroll_s": 1.0, "preroll_converged": False})
    assert verdict.code == EXIT_PROBLEMS and verdict.status.startswith("done with problems: ")
    assert list(verdict.problems) == ["late_cycles", "preroll_timed_out"]  # summary.json's "problems"
    assert text.startswith("Verdict: **done with problems** (`python -m hardware.run` exits with status 4: ")
    assert "tdcr-twin track" not in (tmp_path / "results.md").read_text()
    listed = [line[2:] for line in text.splitlines() if line.startswith("- ")]
    assert listed == list(verdict.problems.values())
    assert "60 of the 300 cycles (20.0 %) of the track phase started late" in listed[0]
    assert "the pre-roll timed out after 1.0 s" in listed[1]


def test_a_run_without_problems_is_tracked_with_exit_status_0(tmp_path):
    # late cycles at the threshold (5 %) are allowed
    cycles = write_log(tmp_path / "log.csv", late_every=int(1 / MAX_LATE_FRACTION))
    verdict, text = results(tmp_path, cycles, info={"preroll_s": 1.0, "preroll_converged": True})
    assert verdict.code == EXIT_DONE and verdict.problems == {} and verdict.checks["late_cycles"] == 15
    assert text == "Verdict: tracked (`python -m hardware.run` exits with status 0).\n"


def test_tracking_problems_join_the_logs_and_a_trip_keeps_its_exit_status(tmp_path):
    # a tip 80 mm off (beyond the 50 mm bound of a 20 mm circle): tdcr-twin track's "diverged",
    # beside the late cycles; the run tripped before its end, so exit status 3, not 4
    cycles = write_log(tmp_path / "log.csv", late_every=4, tip_error_m=0.08)
    verdict, text = results(tmp_path, cycles, info={"preroll_s": 1.0, "preroll_converged": True},
                            status="tripped: tendon 4 at 61.0 N", code=EXIT_TRIPPED)
    assert verdict.code == EXIT_TRIPPED and verdict.status == "tripped: tendon 4 at 61.0 N"
    assert list(verdict.problems) == ["late_cycles", "diverged"]
    assert text.startswith("Verdict: **tripped: tendon 4 at 61.0 N** (`python -m hardware.run` exits with "
                           "status 3):\n\n")
    assert [line[2:] for line in text.splitlines() if line.startswith("- ")] == list(verdict.problems.values())


@pytest.mark.parametrize("code, words", [(0, "tracked"), (4, "done with problems"), (3, "**tripped: x**"),
                                         (130, "**interrupted (signal SIGINT)**"), (1, "**error: boom**")])
def test_the_verdict_sentence_says_each_exit_status(code, words):
    status = {3: "tripped: x", 130: "interrupted (signal SIGINT)", 1: "error: boom"}.get(code, "done")
    sentence = results_verdict(status, code)
    assert words in sentence and f"`python -m hardware.run` exits with status {code}" in sentence
