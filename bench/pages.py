"""The generated blocks of README.md and the docs pages:

    .venv/bin/python -m bench.pages [--check] [--page FILE ...]        (or: make results)

Two kinds of block, each between an opening and a closing comment:

- ``<!-- bench:NAME -->`` ... ``<!-- /bench:NAME -->``: a measured table, made from
  ``bench/results/NAME.md`` (markdown, as it is) or ``NAME.txt`` (a bench's printout, in a
  code block). A bench run with ``--save`` refreshes its file; this puts it into the pages.
- ``<!-- help:COMMAND -->`` ... ``<!-- /help:COMMAND -->``: what ``COMMAND --help`` prints
  (run from the checkout at 100 columns, in a code block), so that the reference of every
  flag is the parser's own text. COMMAND is ``tdcr-twin SUB``, ``python -m MODULE [SUB]``
  or ``python training/SCRIPT.py``; ``python`` is this interpreter.

Nothing else in a page changes. ``--check`` writes nothing and exits 1, naming the pages
and blocks, if a page is not what the saved tables and the parsers make (the test suite
checks the same, so a hand edit of a generated block fails it: edit the saved table, or
re-run the bench; change a flag's help in its parser).
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from functools import lru_cache
from pathlib import Path

from bench.common import RESULTS

ROOT = Path(__file__).resolve().parents[1]
PAGES = (ROOT / "README.md", ROOT / "docs" / "results.md", ROOT / "docs" / "cli.md",
         ROOT / "docs" / "training.md", ROOT / "docs" / "hardware.md", ROOT / "docs" / "robustness.md")
BLOCK = re.compile(r"(?P<open><!-- (?P<kind>bench|help):(?P<name>[^>]+?) -->\n)(?P<body>.*?)"
                   r"(?P<close><!-- /(?P=kind):(?P=name) -->)", re.S)
HELP_COLUMNS = 100


def table(name: str, results: Path = RESULTS) -> str:
    """The page text of the saved table ``name`` (ending with a newline)."""
    md, txt = results / f"{name}.md", results / f"{name}.txt"
    if md.exists() and txt.exists():
        raise ValueError(f"both {md} and {txt} exist: keep the one the bench writes")
    if md.exists():
        return md.read_text()
    if txt.exists():
        return "```\n" + txt.read_text() + "```\n"
    raise FileNotFoundError(f"block bench:{name} has no saved table {md} or {txt}")


def argv_of(command: str) -> list[str]:
    """The process to run for ``command --help``: ``tdcr-twin SUB`` is the installed entry
    point's module (``sim2real.cli``), ``python`` this interpreter."""
    words = command.split()
    if words[0] == "tdcr-twin":
        return [sys.executable, "-m", "sim2real.cli", *words[1:]]
    if words[0] == "python":
        return [sys.executable, *words[1:]]
    raise ValueError(f"help block {command!r}: a command starts with tdcr-twin or python")


@lru_cache(maxsize=None)
def help_text(command: str) -> str:
    """``command --help`` as a code block, run in the checkout at ``HELP_COLUMNS`` columns.
    The program name argparse prints for the entry point is put back to ``tdcr-twin``."""
    env = dict(os.environ, COLUMNS=str(HELP_COLUMNS), PYTHONPATH=str(ROOT))
    proc = subprocess.run([*argv_of(command), "--help"], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=120)
    if proc.returncode != 0:
        raise RuntimeError(f"`{command} --help` exited {proc.returncode}: {proc.stderr.strip()[-400:]}")
    text = proc.stdout.replace(sys.executable, "python")
    return "```\n" + "\n".join(ln.rstrip() for ln in text.rstrip("\n").split("\n")) + "\n```\n"


def block(kind: str, name: str, results: Path = RESULTS) -> str:
    return table(name, results) if kind == "bench" else help_text(name)


def render(page: str, results: Path = RESULTS) -> str:
    """``page`` with every block made anew."""
    return BLOCK.sub(lambda m: m["open"] + block(m["kind"], m["name"], results) + m["close"], page)


def stale(page: str, results: Path = RESULTS) -> list[str]:
    """The blocks of ``page`` (``kind:name``) that differ from what they are made from."""
    return [f"{m['kind']}:{m['name']}" for m in BLOCK.finditer(page)
            if m["body"] != block(m["kind"], m["name"], results)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.pages", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 if a page is out of date")
    ap.add_argument("--page", type=Path, action="append", help="a page to make (default: README.md and docs/)")
    ap.add_argument("--results", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    out_of_date = 0
    for page in args.page or PAGES:
        text = page.read_text()
        names = [f"{m['kind']}:{m['name']}" for m in BLOCK.finditer(text)]
        if not names:
            ap.error(f"{page} has no generated blocks")
        changed = stale(text, args.results)
        out_of_date += bool(changed)
        if args.check:
            if changed:
                print(f"{page}: blocks {', '.join(changed)} differ from what makes them (run `make results`; "
                      "edit the saved table or the parser's help, not the page)", file=sys.stderr)
            continue
        if changed:
            page.write_text(render(text, args.results))
        print(f"{page}: {len(names)} blocks, {len(changed)} rewritten ({', '.join(changed) or 'none'})")
    return 1 if args.check and out_of_date else 0


if __name__ == "__main__":
    raise SystemExit(main())
