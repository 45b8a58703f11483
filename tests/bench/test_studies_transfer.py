"""Smoke test of bench/studies/transfer.py on `default` with one held-out twin: the PCC and
nominal-twin columns are the README's (bench/results/transfer.txt)."""

from bench.studies.transfer import NAMES, main
from tests.bench.bench_output import rows_after, run_bench, saved


def test_transfer_one_twin(capsys):
    lines = run_bench(main, ["--twins", 1, "--arms", "default"], capsys)
    rows = rows_after(lines, "path  robot")
    assert [r[2] for r in rows] == list(NAMES)
    readme = {r[2]: r for r in (ln.split() for ln in saved("transfer").splitlines()) if r[:2] == ["eq15", "default"]}
    assert [r[3:5] for r in rows] == [readme[n][3:5] for n in NAMES]  # PCC and nominal twin
    drl = next(r for r in rows if r[2] == "drl")
    assert drl[8:10] == ["of", "1"]  # DRL < fuzzy counted over the held-out twins
    assert rows[-1][2] == "online-jacobian" and rows[-1][-2:] == ["twin", "entry"]  # the peer's one entry
