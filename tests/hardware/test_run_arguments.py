"""The numeric arguments of ``python -m hardware.run`` outside their ranges are refused by the
parser (exit status 2, the flag named) before the run opens its port or writes its folder."""

import os
import select
import subprocess
import sys

import pytest

from tests.hardware.emulated_runs import ROOT


@pytest.mark.parametrize("flag, value", [
    ("--duration", "-5"), ("--duration", "0"), ("--duration", "nan"), ("--duration", "inf"),
    ("--time-scale", "0"), ("--time-scale", "-1"), ("--time-scale", "inf"),
    ("--preroll-s", "-1"), ("--preroll-s", "0"),
    ("--max-late-fraction", "-0.1"), ("--max-late-fraction", "1.5"), ("--max-late-fraction", "nan"),
])
def test_an_out_of_range_number_exits_2_naming_the_flag_before_the_port_opens(tmp_path, flag, value):
    # the port: a pseudo-terminal whose other end this test holds, so that whatever a run
    # would send (the PINGs of Rig.open) arrives here
    master, slave = os.openpty()
    out = tmp_path / "run"
    try:
        proc = subprocess.run([sys.executable, "-m", "hardware.run", "--port", os.ttyname(slave),
                               "--cameras", "0,1", "--camera-models", "a.json,b.json", "--controller", "fixed",
                               "--out", str(out), "--no-progress", flag, value],
                              cwd=ROOT, capture_output=True, text=True, timeout=60)
        readable, _, _ = select.select([master], [], [], 0.2)
    finally:
        os.close(master)
        os.close(slave)
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = proc.stderr.strip().splitlines()
    assert lines[-1].startswith(f"python -m hardware.run: error: argument {flag}: "), proc.stderr
    assert repr(value) in lines[-1]
    assert not readable  # not a byte on the port
    assert not out.exists()  # no output folder, no log


def test_numbers_in_range_are_parsed_as_given():
    from hardware.run import build_parser

    args = build_parser().parse_args(["--port", "/dev/null", "--duration", "2.5", "--time-scale", "0.5",
                                      "--preroll-s", "30", "--max-late-fraction", "0"])
    assert (args.duration, args.time_scale, args.preroll_s, args.max_late_fraction) == (2.5, 0.5, 30.0, 0.0)
    defaults = build_parser().parse_args(["--port", "/dev/null"])
    assert defaults.duration is None and defaults.preroll_s == 8.0
    from hardware.run import connect

    connect(defaults)  # without --emulator: the port as given, at time scale 1
    assert (defaults.port, defaults.time_scale) == ("/dev/null", 1.0)
