"""Smoke test of bench/studies/cosserat_rods.py on a few SoRoSim shapes (../shared/data)."""

from bench.studies.cosserat_rods import DATA, main
from tests.bench.bench_output import markdown_column, rows_after, run_bench, saved, saved_markdown
from tests.shared_data import missing


def test_cosserat_rods_few_shapes(capsys, tmp_path):
    if not DATA.is_dir():
        missing(DATA, "the SoRoSim static shapes")
    lines = run_bench(main, ["--shapes", 3, "--study-shapes", 1, "--save", tmp_path], capsys)
    rows = rows_after(lines, "rod")
    assert [(r[0], r[1], r[2], r[3]) for r in rows[:2]] == [("steel", "40", "False", "3"), ("tpu", "40", "False", "3")]
    assert len(rows) == 8
    mean, worst = (float(v.removesuffix("%")) for v in rows[0][4:6])
    assert mean <= 0.3 and worst <= 1.0  # the steel rod's target, % of its length
    assert markdown_column(saved_markdown(tmp_path, "cosserat_rods")) == markdown_column(saved("cosserat_rods"))
