"""What every bench shares: its command line, its footer and its saved table.

    def main(argv=None) -> int:
        ap = parser(__doc__)                       # the docstring is the help; adds --save
        ap.add_argument("--quick", action="store_true")
        args = ap.parse_args(argv)
        with Bench("statics", args) as bench:      # times the run, prints the footer at the end
            with bench.table():                    # what this prints is the README's table
                print(...)
        return 0

    if __name__ == "__main__":
        raise SystemExit(main())

- Footer: ``wall time X s, peak memory Y MiB`` (this process's peak resident set), printed
  when the ``with`` block ends, or earlier by ``bench.footer(note)`` with a note after it.
- Saved table (``--save [DIR]``): the lines printed inside ``bench.table()`` go to
  ``DIR/NAME.txt`` (shown as printed, in a code block), markdown handed to ``bench.keep`` to
  ``DIR/NAME.md`` (or ``NAME_PART.md``); a bench that marks neither saves all it printed.
  DIR is ``bench/results`` by default, from which ``python -m bench.pages`` rewrites the
  measured tables of README.md and docs/results.md.
- Threads: nothing is set at import. ``Bench(..., torch_threads=1)`` sets torch's count in
  the benches that use torch. NumPy's OpenBLAS pool is sized once, when NumPy is imported,
  so the one-core figures are measured with ``OMP_NUM_THREADS=1`` in the environment: the
  Makefile's targets and the documented commands pass it, a bench started without it says
  so on stderr, and ``child_env()`` gives a process the bench starts one thread.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import resource
import sys
import time
from pathlib import Path

from training.threads import THREAD_VARS

RESULTS = Path(__file__).resolve().parent / "results"
# the --quick runs of the studies on the workspace benchmark's paths: two of its BENCHMARK_PATH_SLOTS
QUICK_SLOTS = (("ellipse", "fast", "high"), ("lissajous", "fast", "low"))


def split_controller(name: str) -> tuple[str, str | None]:
    """A bench's controller name -> (``make_controller``'s controller, its law): "fixed-paper" is
    the fixed controller with the paper's law, "fixed" the default law, "online-jacobian" the
    model-less peer (its own law)."""
    return (name[:-len("-paper")], "paper") if name.endswith("-paper") else (name, None)


def comma_list(ap: argparse.ArgumentParser, text: str, known, what: str) -> list[str]:
    """The comma-separated names of ``text``, each one of ``known`` (else ``ap.error``, naming ``what``)."""
    names = [v for v in text.split(",") if v]
    for name in names:
        if name not in known:
            ap.error(f"unknown {what} {name!r}; available: {', '.join(known)}")
    return names


def parser(doc: str) -> argparse.ArgumentParser:
    """The bench's argument parser: its module docstring as the help, and ``--save [DIR]``."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--save", nargs="?", const=str(RESULTS), metavar="DIR",
                    help=f"write the table the README shows to DIR/NAME.txt or .md (DIR default: {RESULTS}); "
                         "`python -m bench.pages` then puts it into the pages")
    return ap


def peak_mib(who: int = resource.RUSAGE_SELF) -> float:
    """This process's peak resident set so far [MiB] (Linux reports ru_maxrss in KiB); with
    ``resource.RUSAGE_CHILDREN``, the largest of its reaped child processes'."""
    return resource.getrusage(who).ru_maxrss / 1024


def child_env() -> dict[str, str]:
    """The environment for a process a bench starts: this one's, with one BLAS/OpenMP thread
    unless the caller's environment says otherwise."""
    return {**{var: "1" for var in THREAD_VARS}, **os.environ}


class _Tee(io.TextIOBase):
    """Writes to ``out`` and keeps a copy of what a bench printed; otherwise it is ``out`` (its
    file descriptor, terminal and encoding, for libraries that ask)."""

    def __init__(self, out):
        self.out, self.text = out, io.StringIO()

    def write(self, s: str) -> int:
        self.text.write(s)
        return self.out.write(s)

    def flush(self) -> None:
        self.out.flush()

    def fileno(self) -> int:
        return self.out.fileno()

    def isatty(self) -> bool:
        return self.out.isatty()

    @property
    def encoding(self) -> str:
        return self.out.encoding


class Bench:
    """One run of a bench: its wall time and peak memory (the footer), and the table it keeps
    for the README (see the module docstring). ``name``: the results file's stem."""

    def __init__(self, name: str, args: argparse.Namespace, *, torch_threads: int | None = None):
        self.name, self.save = name, getattr(args, "save", None)
        if self.save and getattr(args, "quick", False) and Path(self.save).resolve() == RESULTS:
            raise SystemExit(f"{name}: --quick is a smoke run; its table does not go into {RESULTS} (the README's): "
                             "drop --quick, or give --save another folder")
        self.tables: list[str] = []  # printed blocks (table())
        self.markdown: dict[str, list[str]] = {}  # results file stem -> markdown blocks (keep())
        self._footer_printed = False
        self._torch_threads = torch_threads

    def __enter__(self) -> Bench:
        if not any(os.environ.get(v) for v in THREAD_VARS[:2]):  # OpenBLAS reads either
            print(f"{self.name}: OMP_NUM_THREADS is not set, so NumPy's BLAS may use every core (the "
                  "README's figures: OMP_NUM_THREADS=1)", file=sys.stderr)
        if self._torch_threads is not None:
            import torch

            torch.set_num_threads(self._torch_threads)
        self._stack = contextlib.ExitStack()
        self._all = self._stack.enter_context(self._tee())
        self._t0 = time.perf_counter()
        return self

    def __exit__(self, kind, value, tb) -> None:
        try:
            if kind is None and not self._footer_printed:
                self.footer()
        finally:
            self._stack.close()
        if kind is None and self.save:
            self._write(Path(self.save))

    @contextlib.contextmanager
    def _tee(self):
        tee = _Tee(sys.stdout)
        with contextlib.redirect_stdout(tee):
            yield tee

    @contextlib.contextmanager
    def table(self):
        """The lines printed inside are (one block of) the table the README shows."""
        with self._tee() as tee:
            yield
        self.tables.append(tee.text.getvalue())

    def keep(self, markdown: str, part: str | None = None) -> None:
        """Keep ``markdown`` (not printed) as the README's table ``NAME`` or ``NAME_PART``."""
        self.markdown.setdefault(self.name + (f"_{part}" if part else ""), []).append(markdown.rstrip("\n") + "\n")

    def footer(self, note: str = "") -> None:
        """Print ``wall time X s, peak memory Y MiB`` and ``note`` after it (once per run)."""
        print(f"wall time {time.perf_counter() - self._t0:.1f} s, peak memory {peak_mib():.0f} MiB{note}")
        self._footer_printed = True

    def _write(self, folder: Path) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        written = []
        if self.tables or not self.markdown:
            text = "".join(self.tables) if self.tables else self._all.text.getvalue()
            written.append(folder / f"{self.name}.txt")
            written[-1].write_text(text.strip("\n") + "\n")
        for stem, parts in self.markdown.items():
            written.append(folder / f"{stem}.md")
            written[-1].write_text("\n".join(parts))
        print(f"saved {', '.join(str(p) for p in written)}", file=sys.stderr)

