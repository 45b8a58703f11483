"""The README as a newcomer uses it: its cheap command blocks run as written, in the order
they appear, from a fresh folder that holds the checkout's files; its links point at files
that exist; it stays short enough to read.

A block is run when the line above its opening fence is ``MARK``: shell blocks with bash
(``set -euo pipefail``: every line must succeed), Python blocks with this interpreter.
``.venv/bin/`` in a command is the environment running these tests.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MARK = "<!-- README command block: run by tests/test_readme.py -->"
FENCE = re.compile(re.escape(MARK) + r"\n```(?P<lang>\w*)\n(?P<body>.*?)\n```", re.S)
LINK = re.compile(r"\]\((?!https?://|#)(?P<target>[^)#\s]+)(?:#[^)]*)?\)")


def blocks() -> list[tuple[str, str]]:
    return [(m["lang"] or "sh", m["body"]) for m in FENCE.finditer(README.read_text())]


@pytest.fixture(scope="module")
def newcomer(tmp_path_factory) -> Path:
    """A folder that looks like a fresh checkout: the project's files (linked, read only in
    spirit: the blocks write into runs/ and arm.toml, which are the folder's own) and
    ``.venv`` as this interpreter's environment."""
    home = tmp_path_factory.mktemp("checkout")
    for p in ROOT.iterdir():
        if p.name not in {".venv", ".git", "runs", "arm.toml"} and not p.name.startswith(".pytest"):
            (home / p.name).symlink_to(p)
    (home / ".venv").symlink_to(Path(sys.prefix))
    return home


def run_block(lang: str, body: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    if lang == "python":
        argv = [sys.executable, "-c", body]
    else:
        argv = ["bash", "-c", "set -euo pipefail\n" + body]
    return subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)


def test_the_marked_blocks_cover_the_cheap_commands():
    text = "\n".join(body for _, body in blocks())
    for command in ("tdcr-twin statics", "tdcr-twin twin-statics", "tdcr-twin track", "tdcr-twin render",
                    "tdcr-twin robot show", "examples/circle.csv", "--gains", "Twin(preset"):
        assert command in text, f"no README command block runs {command!r}"
    assert "python" in {lang for lang, _ in blocks()}


def test_the_readme_blocks_run_as_written_in_order(newcomer):
    """One test for all blocks, in the README's order, since later blocks use what earlier
    ones wrote (arm.toml)."""
    for i, (lang, body) in enumerate(blocks()):
        out = run_block(lang, body, newcomer)
        assert out.returncode == 0, f"README block {i + 1} ({lang}) failed:\n{body}\n--- stderr:\n{out.stderr[-3000:]}"
    runs = newcomer / "runs"
    for made in ("eq15/tracking.mp4", "eq15/metrics.json", "circle/tracking.png", "mine/results.md",
                 "eq17/metrics.json", "render/bend.mp4", "render/sweep.mp4", "arm/metrics.json"):
        assert (runs / made).is_file(), f"the README's commands did not write runs/{made}"
    assert (newcomer / "arm.toml").read_text().startswith("name = ")


def test_the_readme_is_short_and_its_links_exist():
    text = README.read_text()
    assert len(text.splitlines()) < 300
    pages = [README, *sorted((ROOT / "docs").glob("*.md"))]
    for page in pages:
        for m in LINK.finditer(page.read_text()):
            target = (page.parent / m["target"]).resolve()
            assert target.exists(), f"{page.relative_to(ROOT)} links to {m['target']}, which does not exist"
    for page in ("cli", "training", "hardware", "results", "tests", "conventions", "overview"):
        assert f"docs/{page}.md" in text, f"the README does not link docs/{page}.md"


def test_a_bad_example_would_fail_here(newcomer):
    """The runner sees a failing line in the middle of a block (a stale flag, say)."""
    out = run_block("sh", ".venv/bin/tdcr-twin robot show default > /dev/null\n"
                          ".venv/bin/tdcr-twin track --trajectory eq15 --no-such-flag --out runs/x\n"
                          "true", newcomer)
    assert out.returncode == 2 and "--no-such-flag" in out.stderr
