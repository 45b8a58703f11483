"""Smoke test of bench/studies/workspace.py: five samples of eq. 15 and one of eq. 17."""

from bench.studies.workspace import main
from tests.bench.bench_output import rows_after, run_bench


def test_workspace_default_arm(capsys):
    lines = run_bench(main, ["--points", 5, "--circle-points", 1], capsys)
    eq15, eq17 = rows_after(lines, "path")
    # The README: the default arm follows eq. 15 with at most 16 N (at t = 3 pi / 2, one of the
    # five samples); the eq. 17 circle is out of its reach.
    assert eq15[:5] == ["eq15", "5", "0", "16.0", "4.71"]
    assert eq17[:3] == ["eq17", "1", "1"]
