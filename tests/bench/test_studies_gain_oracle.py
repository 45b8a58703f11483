"""Smoke test of bench/studies/gain_oracle.py: two Nelder-Mead steps on the PCC plant."""

from bench.studies.gain_oracle import main
from tests.bench.bench_output import run_bench


def test_gain_oracle_two_steps(capsys):
    lines = run_bench(main, ["--evals", 2, "--plants", "pcc", "--moves", 2], capsys)
    start = next(i for i, ln in enumerate(lines) if ln.startswith("gains"))
    # gains<15, path<9, then PCC RMSE, max T, twin RMSE, max T
    rows = {(ln[:15].strip(), ln[16:25].strip()): [float(v.rstrip("mN")) for v in ln[26:].split()]
            for ln in lines[start + 1:start + 7]}
    assert set(rows) == {(g, p) for g in ("baseline", "eq15-opt pcc") for p in ("eq15", "moves s0", "moves s1")}
    # The paper law's fixed baseline along eq. 15: the README's 13.2 mm (PCC) and 22.1 mm (twin).
    assert rows[("baseline", "eq15")][0::2] == [13.2, 22.1]
    # Nelder-Mead keeps the best point it saw: the optimum is no worse than where it started.
    assert rows[("eq15-opt pcc", "eq15")][0] <= rows[("baseline", "eq15")][0]
