"""Smoke test of bench/studies/validate_twin.py on a few tension sets, and its README tables."""

from bench.studies.validate_twin import main
from tests.bench.bench_output import markdown_column, rows_after, run_bench, saved, saved_markdown


def test_validate_twin_few_sets(capsys, tmp_path):
    lines = run_bench(main, ["--sets", 3, "--study-sets", 2, "--links", "1,2", "--plot", tmp_path / "p.png",
                             "--save", tmp_path], capsys)
    rows = rows_after(lines, "robot    gravity")
    assert len(rows) == 12 and all(r[-1] == "0" for r in rows)  # none unsettled
    tip_rms = {(r[0], r[1], r[2]): float(r[3].removesuffix("%")) for r in rows}
    # The twin has the Simpson PCC's physics (the lever arm averaged over a subsegment), not
    # CCsub's (at its first disk): it is nearer the first on every robot and gravity.
    for (robot, gravity, variant), e in tip_rms.items():
        if variant == "simpson":
            assert e < tip_rms[(robot, gravity, "start")]
    assert (tmp_path / "p.png").stat().st_size > 0
    assert markdown_column(saved_markdown(tmp_path, "validate_twin")) == markdown_column(saved("validate_twin"))
    links = saved_markdown(tmp_path, "validate_twin_links")
    assert markdown_column(links)[2:] == markdown_column(saved("validate_twin_links"))[2:]  # the rows
    assert links.splitlines()[0] == "| links per subsegment | 1 | 2 (default) |"
