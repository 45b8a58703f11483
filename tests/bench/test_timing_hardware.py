"""Smoke test of bench/timing/hardware.py (``--quick``, one short tracking run): the bus
cycle through the dynamixel-sdk on the emulator, camera triangulation, and hardware.run."""

import sys

from bench.timing.hardware import main
from hardware.bus.servos import BusError
from tests.bench.bench_output import rows_after, run_bench

# The emulator, the controller and the test share two cores. On a loaded machine the emulator
# answers late (the CI run that added this saw 24 ms per position read instead of 3 ms), and
# hardware.run then trips, rightly: a bus timeout, a stale load-cell sample, a servo still
# short of its command when the stuck check looks, or a write in the bench's own bus cycle that
# is not acknowledged twice. Such a run did not get to what this test is about, so it is tried
# again slower than real time (the emulated_runs.py policy in tests/hardware: 2x, 4x the wall
# time per robot second); the last attempt is judged as it is.
# The first attempt runs the bench's default time scale, the one users run.
ATTEMPT_TIME_SCALES = (1.5, 3.0, 6.0)


def test_hardware_quick(capsys, tmp_path):
    for attempt, scale in enumerate(ATTEMPT_TIME_SCALES, 1):
        argv = ["--quick", "--controllers", "fixed", "--duration", "0.5", "--time-scale", f"{scale:g}",
                "--out", tmp_path / f"attempt{attempt}"]
        try:
            lines = run_bench(main, argv, capsys)
        except BusError as e:  # the bench's own bus cycle: two 34 ms timeouts in a row on one write
            if attempt == len(ATTEMPT_TIME_SCALES):
                raise
            capsys.readouterr()  # what the failed attempt printed
            print(f"attempt {attempt}: {e}", file=sys.stderr)
            continue
        run = rows_after(lines, "gains")[0]
        if run[-1] != "tripped":
            break
        print(f"attempt {attempt} (time scale {scale:g}) tripped:", *[ln for ln in lines if "tripped" in ln], file=sys.stderr)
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
    assert any(ln.startswith(f"eq. 17 on the emulator (time scale {scale:g};") for ln in lines)
    # It ran to the end (half a second of eq. 17 on a busy machine may report late cycles: "problems").
    assert run[0] == "fixed" and run[-1] in ("done", "problems") and int(run[3]) > 0, "\n".join(lines)
    assert float(run[1].removesuffix("mm")) < 20.0  # RMSE; README: 2.3-2.7 mm over the whole circle
