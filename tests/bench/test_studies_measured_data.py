"""Smoke test of bench/studies/measured_data.py on the first rows of FTDCR v4 (../shared/data)."""

import re

from bench.studies.measured_data import main
from tests.bench.bench_output import run_bench
from tests.shared_data import DATA, missing


def test_measured_data_few_rows(capsys):
    if not (DATA / "sysid_ftdcr_v4").is_dir():
        missing(DATA / "sysid_ftdcr_v4", "the FTDCR v4 recordings")
    lines = run_bench(main, ["--data", DATA, "--robots", "ftdcr_v4", "--rows", 20, "--twin-stride", 5,
                             "--twin-nfev", 1, "--spring-nfev", 2], capsys)
    start = lines.index("| robot | model | parameters | val raw mm | raw % | val centered mm | centered % | wall s | "
                        "peak RSS MB |")
    rows = [ln.strip("|").split("|") for ln in lines[start + 2:start + 8]]
    models = ("pcc_kinematic", "pcc_spring", "twin")
    assert [(r[0].strip(), r[1].strip(), r[2].split(":")[0].strip()) for r in rows] == [
        ("ftdcr_v4", m, k) for k in ("nominal", "identified") for m in models]
    # Least squares never leaves the training error above where it started.
    fits = [re.search(r"train\S* centered ([\d.]+) -> ([\d.]+) mm", ln) for ln in lines if ln.startswith("- ftdcr_v4")]
    fits = [m for m in fits if m]
    assert len(fits) == 5 and all(float(m[2]) <= float(m[1]) for m in fits)
