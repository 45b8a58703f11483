"""Smoke test of bench/studies/robustness.py (``--quick``: `default`, fixed, 2 twins each side):
every condition's row, its run count, the picture and results.json, and the delay rows near
the nominal one (the compliance baselines predict the tip over the camera's delay)."""

import json

from bench.studies.robustness import DELAYS_MS, inside_draws, main, outside_draws
from tests.bench.bench_output import rows_after, run_bench


def test_robustness_quick(capsys, tmp_path):
    lines = run_bench(main, ["--quick", "--workers", 1, "--out", tmp_path], capsys)
    rows = {" ".join(r[3:-3]): r for r in rows_after(lines, "path  robot")}
    assert list(rows) == ["nominal", *(f"delay {ms} ms" for ms in DELAYS_MS), "USB camera", "payload 20 g", "inside",
                          "outside", "inside + 100 ms"]
    runs = {c: int(r[-1].split("/")[1]) for c, r in rows.items()}
    assert runs == {c: {"USB camera": 3, "inside": 2, "outside": 2, "inside + 100 ms": 2}.get(c, 1) for c in rows}
    assert all(0 <= int(r[-1].split("/")[0]) <= runs[c] for c, r in rows.items())
    mm = {c: float(r[-3].removesuffix("mm")) for c, r in rows.items()}
    for ms in DELAYS_MS:
        assert mm[f"delay {ms} ms"] < 1.5 * mm["nominal"]
    assert (tmp_path / "robustness.png").stat().st_size > 10_000
    record = json.loads((tmp_path / "results.json").read_text())
    assert len(record["default"]["fixed"]["inside"]["runs"]) == 2


def test_the_bench_s_twins_are_its_own_and_on_their_sides_of_the_training_ranges():
    inside, outside = inside_draws(6, 20), outside_draws(6, 20)
    assert all(0.5 <= d["damping_scale"] <= 2.0 and 0 <= d["tendon_friction_n"].min() and
               d["tendon_friction_n"].max() <= 2.0 for d in inside)
    assert all((0.3 <= d["damping_scale"] <= 0.5 or 2.0 <= d["damping_scale"] <= 3.0) and
               d["tendon_friction_n"].min() >= 2.0 and d["tendon_friction_n"].max() <= 3.0 for d in outside)
    assert sum(d["damping_scale"] < 1 for d in outside) not in (0, 20)  # both sides drawn
    assert inside_draws(6, 3)[0]["damping_scale"] == inside[0]["damping_scale"]  # seeded


def test_the_workspace_rows_run_on_worker_processes(capsys, tmp_path):
    """``--workspace`` on 2 processes (a path's reference is a closure, which does not pickle:
    the workers draw the paths themselves): a row per condition, every hold and path counted."""
    lines = run_bench(main, ["--quick", "--workspace", "--workers", 2, "--out", tmp_path], capsys)
    ws = [ln.split() for ln in lines if ln.startswith("ws ")]
    assert [" ".join(r[3:-8]) for r in ws] == ["nominal", "delay 100 ms", "inside"]
    for r in ws:
        held, holds = map(int, r[-7].split("/"))
        tracked, paths = map(int, r[-1].split("/"))
        assert holds == 4 and 0 <= held <= holds and paths >= 1 and 0 <= tracked <= paths
