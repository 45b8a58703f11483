"""Smoke test of bench/studies/control.py (``--quick``: eq. 15 only): the step times, and
the tracking rows, which must be the README's (bench/results/control.txt) but for the wall
time: the README's figures reproduce."""

from bench.studies.control import main
from tests.bench.bench_output import rows_after, run_bench, saved


def test_control_quick_reproduces_the_readme(capsys):
    lines = run_bench(main, ["--quick"], capsys)
    steps = [ln for ln in lines if ln.startswith("controller step (")]
    # (a number only: one pass over 20 configurations, minus a kinematics-only pass, is noise
    # on a loaded machine; the full run takes the best of five passes over 200)
    assert len(steps) == 4 and all(ln.split(": ")[1].split()[0].lstrip("-").replace(".", "").isdigit() for ln in steps)
    rows = rows_after(lines, "path  robot")[:8]
    readme = [ln.split() for ln in saved("control").splitlines()[1:] if ln.startswith("eq15")]
    assert len(rows) == len(readme) == 8
    assert [r[:-1] for r in rows] == [r[:-1] for r in readme]  # every column but the wall time
    assert "every run within the tension limits and with max error < 100 mm: yes" in lines
