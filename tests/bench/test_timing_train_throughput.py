"""Smoke test of bench/timing/train_throughput.py: a few updates and frames of each part."""

import re

from bench.timing.train_throughput import main
from tests.bench.bench_output import run_bench


def test_train_throughput_tiny(capsys):
    lines = run_bench(main, ["--updates", 150, "--frames", 200, "--random-frames", 100, "--paths", 1], capsys)
    rates = {ln.split()[0]: ln for ln in lines if ln.startswith(("  torchrl ", "  direct "))}
    assert set(rates) == {"torchrl", "direct"}
    per_s = {k: [float(x) for x in re.findall(r"(\d+) /s", v)] for k, v in rates.items()}  # 12 obs, Pendulum
    # DirectDDPG exists because TorchRL's DDPGLoss spends most of an update swapping parameters:
    # it is faster (about twice on both observation sizes, README).
    assert sum(per_s["direct"]) > sum(per_s["torchrl"])
    loops = [ln for ln in lines if ln.startswith("  ours")]
    assert len(loops) == 4 and all(float(ln.split()[-1]) > 0 for ln in loops)
