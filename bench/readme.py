"""README.md's measured tables from the benches' saved tables:

    .venv/bin/python -m bench.readme [--check]        (or: make results)

Each block of README.md between ``<!-- bench:NAME -->`` and ``<!-- /bench:NAME -->`` is made
from ``bench/results/NAME.md`` (markdown, as it is) or ``NAME.txt`` (a bench's printout, in a
code block). A bench run with ``--save`` refreshes its file; this puts it into the README,
and nothing else in the README changes. ``--check`` writes nothing and exits 1, naming the
blocks, if the README is not what the saved tables make (the test suite checks the same, so
a hand edit of a generated block fails it: edit the saved table, or re-run the bench).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from bench.common import RESULTS

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCK = re.compile(r"(?P<open><!-- bench:(?P<name>[\w-]+) -->\n)(?P<body>.*?)(?P<close><!-- /bench:(?P=name) -->)",
                   re.S)


def block(name: str, results: Path = RESULTS) -> str:
    """The README text of the saved table ``name`` (ending with a newline)."""
    md, txt = results / f"{name}.md", results / f"{name}.txt"
    if md.exists() and txt.exists():
        raise ValueError(f"both {md} and {txt} exist: keep the one the bench writes")
    if md.exists():
        return md.read_text()
    if txt.exists():
        return "```\n" + txt.read_text() + "```\n"
    raise FileNotFoundError(f"README block bench:{name} has no saved table {md} or {txt}")


def render(readme: str, results: Path = RESULTS) -> str:
    """``readme`` with every bench block made from the saved tables in ``results``."""
    return BLOCK.sub(lambda m: m["open"] + block(m["name"], results) + m["close"], readme)


def stale(readme: str, results: Path = RESULTS) -> list[str]:
    """The names of the blocks of ``readme`` that differ from their saved tables."""
    return [m["name"] for m in BLOCK.finditer(readme) if m["body"] != block(m["name"], results)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 if the README is out of date")
    ap.add_argument("--readme", type=Path, default=README)
    ap.add_argument("--results", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    text = args.readme.read_text()
    names = [m["name"] for m in BLOCK.finditer(text)]
    if not names:
        ap.error(f"{args.readme} has no <!-- bench:NAME --> blocks")
    changed = stale(text, args.results)
    if args.check:
        if changed:
            print(f"{args.readme}: blocks {', '.join(changed)} differ from {args.results} "
                  "(run `make results`, or edit the saved table rather than the README)", file=sys.stderr)
        return 1 if changed else 0
    if changed:
        args.readme.write_text(render(text, args.results))
    print(f"{args.readme}: {len(names)} blocks, {len(changed)} rewritten ({', '.join(changed) or 'none'})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
