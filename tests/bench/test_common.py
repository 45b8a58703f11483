"""bench.common: the footer, the saved tables, the threads of child processes."""

import argparse

import pytest

from bench.common import Bench, child_env, parser
from tests.bench.bench_output import FOOTER


def test_footer_and_saved_tables(capsys, tmp_path):
    args = parser("doc").parse_args(["--save", str(tmp_path)])
    with Bench("demo", args) as bench:
        print("before")
        with bench.table():
            print("kept 1")
        print("between")
        with bench.table():
            print("kept 2")
        bench.keep("| a |\n|---|\n| 1 |", part="x")
    out = capsys.readouterr().out.splitlines()
    assert out[:4] == ["before", "kept 1", "between", "kept 2"] and FOOTER.match(out[4]) and len(out) == 5
    assert (tmp_path / "demo.txt").read_text() == "kept 1\nkept 2\n"
    assert (tmp_path / "demo_x.md").read_text() == "| a |\n|---|\n| 1 |\n"


def test_nothing_marked_saves_the_whole_printout(capsys, tmp_path):
    with Bench("all", parser("doc").parse_args(["--save", str(tmp_path)])) as bench:
        print("row")
        bench.footer(" (note)")
    assert capsys.readouterr().out.endswith(" MiB (note)\n")
    saved = (tmp_path / "all.txt").read_text().splitlines()
    assert saved[0] == "row" and FOOTER.match(saved[1]) and saved[1].endswith("(note)") and len(saved) == 2


def test_a_failed_run_prints_no_footer_and_saves_nothing(capsys, tmp_path):
    with pytest.raises(RuntimeError):
        with Bench("failed", argparse.Namespace(save=str(tmp_path))):
            print("partial")
            raise RuntimeError("boom")
    assert capsys.readouterr().out == "partial\n"
    assert list(tmp_path.iterdir()) == []


def test_child_env_gives_one_thread_unless_set(monkeypatch):
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")
    env = child_env()
    assert env["OMP_NUM_THREADS"] == "1" and env["OPENBLAS_NUM_THREADS"] == "2"


def test_a_quick_run_is_not_saved_into_the_pages_tables():
    args = parser("doc").parse_args(["--save"])
    args.quick = True
    with pytest.raises(SystemExit, match="--quick is a smoke run"):
        Bench("demo", args)
