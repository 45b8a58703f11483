"""README.md's measured tables are what ``python -m bench.readme`` makes from bench/results/:
a hand edit of a generated block fails here (edit the saved table, or re-run the bench with
--save, then ``make results``)."""

from bench.readme import BLOCK, README, main, render, stale
from bench.common import RESULTS


def test_readme_is_generated_from_the_saved_tables():
    text = README.read_text()
    names = [m["name"] for m in BLOCK.finditer(text)]
    assert len(names) == len(set(names)) >= 10
    assert stale(text) == [], "README.md blocks differ from bench/results/: run `make results`"
    assert render(text) == text  # idempotent: generating again changes nothing
    assert main(["--check"]) == 0


def test_a_hand_edit_is_found_and_undone(tmp_path, capsys):
    text = README.read_text()
    edited = text.replace("| 6.0 / 7.1 ms |", "| 5.0 / 7.1 ms |", 1)
    assert edited != text
    readme = tmp_path / "README.md"
    readme.write_text(edited)
    assert stale(edited) == ["statics"]
    assert main(["--check", "--readme", str(readme)]) == 1
    assert main(["--readme", str(readme)]) == 0
    assert readme.read_text() == text


def test_a_saved_table_refreshes_its_block(tmp_path):
    results = tmp_path / "results"
    results.mkdir()
    for p in RESULTS.iterdir():
        (results / p.name).write_text(p.read_text())
    (results / "transfer.txt").write_text("new table\n")
    out = render(README.read_text(), results)
    assert "<!-- bench:transfer -->\n```\nnew table\n```\n<!-- /bench:transfer -->" in out
    assert stale(out) == ["transfer"]  # every other block as it was
