"""Smoke test of bench/timing/hardware.py (``--quick``, one short tracking run): the bus
cycle through the dynamixel-sdk on the emulator, camera triangulation, and hardware.run."""

from bench.timing.hardware import DEFAULT_TIME_SCALE, main
from hardware.bus.servos import BusError
from tests.bench.bench_output import rows_after, run_bench

# The run this test makes is timing-sensitive, and not only through late answers. The
# emulator, the controller and the test share two cores; on a slow or loaded machine each bus
# transaction takes longer in robot time (the CI run that added this saw 24 ms per position
# read instead of 3 ms). hardware.run then trips, rightly: a bus timeout, a stale load-cell
# sample, or - the commonest - the compliance law's fixed gains swinging the arm away in the
# pre-roll of eq. 17 until tendon 6's servo sits at its angle limit short of 40 N (those
# gains have little margin for the cascade's latency: at time scale 1.5 they diverged in 3 of
# 3 pre-rolls on this machine on December 22, at 4 they converged in 3 s; the issue note
# says more). None of that is what this smoke test is about, so a tripped run is tried again
# slower than real time (the emulated_runs.py policy in tests/hardware: 2x, 4x the wall time
# per robot second), and a write of the bench's own bus cycle that is not acknowledged twice
# is simply tried again (that part runs at time scale 1). The last attempt is judged as it
# is; the first runs the bench's default time scale, the one users run.
ATTEMPT_TIME_SCALES = (DEFAULT_TIME_SCALE, 2 * DEFAULT_TIME_SCALE, 4 * DEFAULT_TIME_SCALE)


def test_hardware_quick(capsys, tmp_path):
    earlier = []  # what the attempts before the last said (shown if the last one fails)
    for attempt, scale in enumerate(ATTEMPT_TIME_SCALES, 1):
        argv = ["--quick", "--controllers", "fixed", "--duration", "0.5", "--time-scale", f"{scale:g}",
                "--out", tmp_path / f"attempt{attempt}"]
        try:
            lines = run_bench(main, argv, capsys)
        except BusError as e:  # the bench's own bus cycle: two 34 ms timeouts in a row on one write
            if attempt == len(ATTEMPT_TIME_SCALES):
                raise
            capsys.readouterr()  # what the failed attempt printed
            earlier.append(f"attempt {attempt}: {e}")
            continue
        run = rows_after(lines, "gains")[0]
        if run[-1] != "tripped":
            break
        earlier.append(f"attempt {attempt} (time scale {scale:g}): " + " | ".join(ln for ln in lines if "tripped" in ln))
    lines = earlier + lines
    cycle = {" ".join(r[:-2]): [float(v.removesuffix("ms")) for v in r[-2:]]
             for r in rows_after(lines, "transaction")[:4]}
    assert list(cycle) == ["sync-write 6 goals", "read 6 positions", "read board", "whole cycle"]
    # (retries are counted, not failed: on a loaded machine the emulator can answer late)
    assert sum(ln.startswith("bus errors: ") for ln in lines) == 1
    # The whole cycle holds the three transactions: its median is at least each of theirs.
    assert all(cycle["whole cycle"][0] >= med for med, _ in cycle.values())
    cameras = [ln for ln in lines if ln.startswith(("  640x480", "  1280x960"))]
    assert len(cameras) == 2 and all(ln.endswith("refused 0") for ln in cameras)
    assert all(float(ln.split("RMS ")[1].split()[0]) < 1.0 for ln in cameras)  # mm; README: 0.38 and 0.31
    assert any(ln.startswith("eq. 17 on the emulator (emulator.toml: damping 1.8x, friction 0.3 N; 1 run(s)")
               for ln in lines)
    assert float(run[-3]) == scale  # the time scale asked for is the one the run had
    # It ran to the end (half a second of eq. 17 on a busy machine may report late cycles: "problems").
    assert run[0] == "fixed" and run[-1] in ("done", "problems") and int(run[3]) > 0, "\n".join(lines)
    assert float(run[1].removesuffix("mm")) < 20.0  # RMSE; README: 2.3-2.7 mm over the whole circle
