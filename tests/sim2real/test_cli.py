"""sim2real.cli: the installed ``tdcr-twin`` is the twin's commands (tdcr_twin.cli) plus the
sim-to-real ones; the twin's command line alone names where those went."""

import subprocess
import sys


def run(module, *args):
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=120)


def commands(module):
    out = run(module, "--help")
    assert out.returncode == 0, out.stderr
    return set(out.stdout.split("{", 1)[1].split("}", 1)[0].split(","))


def test_the_command_is_the_twins_commands_and_the_sim_to_real_ones():
    twin, full = commands("tdcr_twin.cli"), commands("sim2real.cli")
    assert {"statics", "twin-statics", "render", "track", "robot", "demo"} <= twin
    assert full - twin == {"validate-kinematics", "identify", "report"}


def test_the_twins_command_line_says_where_the_sim_to_real_commands_went():
    out = run("tdcr_twin.cli", "identify", "--log", "log.csv", "--out", "x")
    assert out.returncode == 2 and out.stdout == ""
    assert "run `tdcr-twin identify ...` (python -m sim2real.cli identify)" in out.stderr

