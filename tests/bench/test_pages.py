"""The generated blocks of README.md and docs/ are what ``python -m bench.pages`` makes: the
measured tables from bench/results/ and every command's ``--help``. A hand edit of a block
fails here (edit the saved table, or re-run the bench with --save, then ``make results``)."""

from bench.common import RESULTS
from bench.pages import BLOCK, PAGES, ROOT, main, render, stale

RESULTS_PAGE = ROOT / "docs" / "results.md"


def test_every_page_is_generated_from_the_saved_tables_and_the_parsers():
    blocks = []
    for page in PAGES:
        text = page.read_text()
        names = [f"{m['kind']}:{m['name']}" for m in BLOCK.finditer(text)]
        assert names, f"{page} has no generated blocks"
        assert stale(text) == [], f"{page}: blocks differ from what makes them: run `make results`"
        assert render(text) == text  # idempotent: generating again changes nothing
        blocks += names
    tables = [b for b in blocks if b.startswith("bench:")]
    assert len(tables) >= 10 and {p.stem for p in RESULTS.iterdir()} <= {b[6:] for b in tables}  # every saved table shown
    assert main(["--check"]) == 0


def test_a_hand_edit_is_found_and_undone(tmp_path, capsys):
    text = RESULTS_PAGE.read_text()
    edited = text.replace("| 6.0 / 7.1 ms |", "| 5.0 / 7.1 ms |", 1)
    assert edited != text
    page = tmp_path / "results.md"
    page.write_text(edited)
    assert stale(edited) == ["bench:statics"]
    assert main(["--check", "--page", str(page)]) == 1
    assert "bench:statics" in capsys.readouterr().err
    assert main(["--page", str(page)]) == 0
    assert page.read_text() == text


def test_a_saved_table_refreshes_its_block(tmp_path):
    results = tmp_path / "results"
    results.mkdir()
    for p in RESULTS.iterdir():
        (results / p.name).write_text(p.read_text())
    (results / "transfer.txt").write_text("new table\n")
    out = render(RESULTS_PAGE.read_text(), results)
    assert "<!-- bench:transfer -->\n```\nnew table\n```\n<!-- /bench:transfer -->" in out
    assert stale(out, results) == [] and stale(out) == ["bench:transfer"]  # every other block as it was


def test_a_help_block_is_the_parsers_text(tmp_path):
    """A flag's help edited in the page is put back from the parser; the program name is the
    installed command's."""
    page = tmp_path / "cli.md"
    page.write_text("# x\n\n<!-- help:tdcr-twin statics -->\n```\nstale\n```\n<!-- /help:tdcr-twin statics -->\n")
    assert stale(page.read_text()) == ["help:tdcr-twin statics"]
    assert main(["--page", str(page)]) == 0
    text = page.read_text()
    assert "usage: tdcr-twin statics" in text and "--tensions" in text and "stale" not in text
