"""Running a bench's ``main`` in the test process and reading what it printed.

Each smoke test (``tests/bench/test_KIND_NAME.py``) runs the real ``main`` of
``bench/KIND/NAME.py`` in a tiny configuration, then checks the table's shape, the footer and
one property that would catch a real mistake."""

import logging
import re
import sys
from pathlib import Path

from bench.common import RESULTS

FOOTER = re.compile(r"^wall time \d+\.\d s, peak memory \d+ MiB")


def run_bench(main, argv, capsys) -> list[str]:
    """The lines ``main(argv)`` printed, after checking that it returned 0 and ended with the
    footer. What a bench sets for its process (torch's thread count, the torchrl logger's
    level) is put back afterwards."""
    torch = sys.modules.get("torch")
    threads = torch.get_num_threads() if torch else None
    level = logging.getLogger("torchrl").level
    try:
        assert main([str(a) for a in argv]) == 0
    finally:
        logging.getLogger("torchrl").setLevel(level)
        if threads is not None:
            torch.set_num_threads(threads)
    lines = capsys.readouterr().out.splitlines()
    assert FOOTER.match(lines[-1]), lines[-1]
    return lines


def rows_after(lines: list[str], header_start: str) -> list[list[str]]:
    """The whitespace-split rows below the header line that starts with ``header_start``, up to
    the first blank line or footer."""
    start = next(i for i, ln in enumerate(lines) if ln.startswith(header_start))
    rows = []
    for ln in lines[start + 1:]:
        if not ln.strip() or FOOTER.match(ln):
            break
        rows.append(ln.split())
    return rows


def saved(name: str) -> str:
    """The saved table ``bench/results/NAME.txt`` or ``.md`` (what the README shows)."""
    path = next(p for p in (RESULTS / f"{name}.txt", RESULTS / f"{name}.md") if p.exists())
    return path.read_text()


def markdown_column(table: str, k: int = 0) -> list[str]:
    """Column ``k`` of a markdown table's rows (header and separator included)."""
    return [ln.strip("|").split("|")[k].strip() for ln in table.strip().splitlines()]


def saved_markdown(folder: Path, name: str) -> str:
    return (folder / f"{name}.md").read_text()
