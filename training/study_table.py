"""One line per DDPG run folder: what its config changes from a reference config, its
validation evaluations and how far its critic is from the Monte-Carlo returns.

    .venv/bin/python training/study_table.py runs/ddpg16/* [--reference configs/ddpg_compliance.json]

Columns: the config values that differ from the reference (over ``training.config.DEFAULT_CONFIG``), frames and training wall time, the first, best and last ``eval.csv`` value (mean
RMSE over the validation paths, or the path RMSE for eq15/eq17 evaluations) and the frames
of the best, and the critic check of the paper's Figure 7C: the median over the run's last
50 complete episodes of Q(s0, a0) / (discounted return from s0) (1.0: the critic predicts
the returns; 0.3: it expects a third of the cost that came).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np



ABSENT = "(default)"


def flat(cfg: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in cfg.items():
        if isinstance(v, dict):
            out.update(flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def run_row(run: Path, reference: dict) -> dict | None:
    from training.config import DEFAULT_CONFIG, merge_config

    try:  # as the run's config would read today: over the training script's defaults
        cfg = flat(merge_config(json.loads(json.dumps(DEFAULT_CONFIG)), json.loads((run / "config.json").read_text()),
                                str(run)))
    except (OSError, ValueError, SystemExit):
        return None
    def value(c, k):  # an env key left out, or null, is the environment's default
        return ABSENT if c.get(k) is None else c[k]

    keys = sorted(set(cfg) | set(reference), key=list({**reference, **cfg}).index)
    changed = {k: value(cfg, k) for k in keys if k != "seed" and value(cfg, k) != value(reference, k)}
    evals, episodes = [], []
    if (run / "eval.csv").exists():
        with open(run / "eval.csv") as f:
            evals = [(int(r["frames"]), float(r["rmse_mm"])) for r in csv.DictReader(f)]
    if (run / "log.csv").exists():
        with open(run / "log.csv") as f:
            episodes = [(float(r["q_start"]), float(r["discounted_return"]), float(r["wall_s"]), int(r["frames"]))
                        for r in csv.DictReader(f)]
    ratios = [q / d for q, d, _, _ in episodes[-50:] if np.isfinite(q) and np.isfinite(d) and d != 0]
    best = min(evals, key=lambda e: e[1]) if evals else (0, float("nan"))
    return {"run": run.name, "changed": changed, "frames": episodes[-1][3] if episodes else 0,
            "wall_s": episodes[-1][2] if episodes else 0.0, "first": evals[0][1] if evals else float("nan"),
            "best": best[1], "best_frames": best[0], "last": evals[-1][1] if evals else float("nan"),
            "q_ratio": float(np.median(ratios)) if ratios else float("nan")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="run folders (with config.json, log.csv, eval.csv)")
    ap.add_argument("--reference", default=str(Path(__file__).resolve().parents[1] / "configs" / "ddpg_compliance.json"),
                    help="config whose values are not repeated in the table")
    args = ap.parse_args(argv)
    from training.config import DEFAULT_CONFIG, merge_config

    try:  # the reference as a run of it would have it: over the training script's defaults
        reference = flat(merge_config(json.loads(json.dumps(DEFAULT_CONFIG)), json.loads(Path(args.reference).read_text()),
                                      args.reference))
    except (OSError, ValueError) as exc:
        ap.error(f"--reference: {exc}")
    rows = [r for r in (run_row(Path(p), reference) for p in args.runs) if r is not None]
    if not rows:
        print("no run folders with a config.json among the arguments", file=sys.stderr)
        return 2
    print(f"{'run':<16} {'frames':>7} {'wall':>6} {'eval first/best/last [mm]':>26} {'best at':>8} {'Q/MC':>5}  changed")
    for r in rows:
        changed = ", ".join(f"{k}={v if v == ABSENT else json.dumps(v)}" for k, v in r["changed"].items()) or "-"
        print(f"{r['run']:<16} {r['frames']:>7} {r['wall_s']:>5.0f}s {r['first']:>8.2f} {r['best']:>8.2f} {r['last']:>8.2f} "
              f"{r['best_frames']:>8} {r['q_ratio']:>5.2f}  {changed}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
