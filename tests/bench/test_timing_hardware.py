"""Smoke test of bench/timing/hardware.py (``--quick``, one short tracking run): the bus
cycle through the dynamixel-sdk on the emulator, camera triangulation, and hardware.run."""

from bench.timing.hardware import main
from tests.bench.bench_output import rows_after, run_bench


def test_hardware_quick(capsys, tmp_path):
    lines = run_bench(main, ["--quick", "--controllers", "fixed", "--duration", "0.5", "--out", tmp_path], capsys)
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
    run = rows_after(lines, "gains")[0]
    # It ran to the end (half a second of eq. 17 on a busy machine may report late cycles: "problems").
    assert run[0] == "fixed" and run[-1] in ("done", "problems") and int(run[3]) > 0, "\n".join(lines)
    assert float(run[1].removesuffix("mm")) < 20.0  # RMSE; README: 2.3-2.7 mm over the whole circle
