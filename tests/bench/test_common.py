"""bench.common: the footer, the saved tables and the old script paths."""

import argparse
import subprocess
import sys
from pathlib import Path

import pytest

from bench.common import MOVED, Bench, child_env, parser
from tests.bench.bench_output import FOOTER

ROOT = Path(__file__).resolve().parents[2]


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


@pytest.mark.parametrize("stem", sorted(MOVED))
def test_old_paths_forward_to_their_module(stem):
    """Every old ``bench/NAME.py`` is a forwarder to a module that exists (its docstring names it)."""
    old = ROOT / "bench" / f"{stem}.py"
    assert f"``python -m {MOVED[stem]}``" in old.read_text()
    assert (ROOT / (MOVED[stem].replace(".", "/") + ".py")).is_file()


def test_old_command_line_still_runs():
    """``python bench/workspace.py ...`` (as the docs said) runs bench.studies.workspace, with the
    deprecation on stderr; `hardware`, beside bench/hardware.py, is still the package."""
    proc = subprocess.run([sys.executable, "bench/workspace.py", "--points", "2", "--circle-points", "1"], cwd=ROOT,
                          capture_output=True, text=True, env=child_env(), timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "bench/workspace.py is deprecated: run `python -m bench.studies.workspace`" in proc.stderr
    assert proc.stdout.splitlines()[1].split()[:2] == ["path", "points"]
    proc = subprocess.run([sys.executable, "bench/hardware.py", "--help"], cwd=ROOT, capture_output=True, text=True,
                          env=child_env(), timeout=120)
    assert proc.returncode == 0 and "--skip-tracking" in proc.stdout, proc.stderr


def test_a_quick_run_is_not_saved_into_the_readme_tables():
    args = parser("doc").parse_args(["--save"])
    args.quick = True
    with pytest.raises(SystemExit, match="--quick is a smoke run"):
        Bench("demo", args)


def test_an_old_path_runs_with_one_thread_unless_the_shell_sets_others():
    """As the old scripts did (they set OMP_NUM_THREADS etc. to 1 before NumPy loaded)."""
    code = ("import os, sys; sys.argv = ['bench/workspace.py', '--help']; from bench.common import forward\n"
            "try:\n    forward('bench/workspace.py')\nexcept SystemExit:\n    pass\n"
            "print(os.environ['OMP_NUM_THREADS'], os.environ['OPENBLAS_NUM_THREADS'])")
    env = {k: v for k, v in child_env().items() if k not in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")}
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split()[-2:] == ["1", "1"]
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                          env={**env, "OMP_NUM_THREADS": "2"}, timeout=120)
    assert proc.stdout.split()[-2:] == ["2", "1"]
