"""Ship a run's best actor as the default DRL-MTJ policy of a robot (and plant).

    .venv/bin/python training/ship_policy.py runs/ddpg [--name drl_mtj_default] [--force]
    .venv/bin/python training/ship_policy.py runs/ddpg_pcc --name drl_mtj_default_pcc --force   # the PCC plant's

``control.baselines.shipped_policy(robot, plant)`` takes ``drl_mtj_ROBOT_PLANT.npz`` for that
plant where it exists, else ``drl_mtj_ROBOT.npz``.

Copies ``actor_best.npz`` to ``tdcr_twin/policies/NAME.npz`` and ``training.png`` to
``NAME_training.png``, and writes ``NAME.md``: the command and seed, the config, the
training summary and the evaluations along the way.

A shipped policy is never overwritten without ``--force``: if any of the three files exists,
nothing is written and the script exits with status 2 and one line naming them. A run folder
without the files it needs, or a ``--name`` that is not a plain file name, is refused the same
way (exit 2, one line ``ship_policy.py: error: ...``).
"""

import argparse
import json
import re
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
POLICIES = ROOT / "tdcr_twin" / "policies"  # where control.baselines.shipped_policy looks
RUN_FILES = ("actor_best.npz", "training.png", "config.json", "summary.json", "eval.csv")  # what a run must have


def add_envelope(run: Path, actor_file: Path) -> None:
    """Give an actor exported before actor files carried their training envelope the one its
    environment has now (``MTJGainTuningEnv.actor_config`` of the environment the run's config
    makes, as training made it: ``training.config.actor_config``)."""
    import numpy as np

    from tdcr_twin.control.drl import DRLGainTuner, save_actor
    from training.config import actor_config

    tuner = DRLGainTuner.load(actor_file)
    if "envelope" in tuner.config:
        return
    envelope = actor_config(json.loads((run / "config.json").read_text())["env"]).get("envelope")
    if envelope is not None:
        weights = [(np.asarray(W, np.float32), np.asarray(b, np.float32)) for W, b in tuner.weights]
        config = {k: v for k, v in tuner.config.items() if k not in ("format", "layers")}
        save_actor(actor_file, weights, {**config, "envelope": envelope})


def shipped_files(dest: Path, name: str) -> list[Path]:
    """The files shipping ``name`` writes into ``dest``: the actor, its curves, its notes."""
    return [dest / f"{name}.npz", dest / f"{name}_training.png", dest / f"{name}.md"]


def refusal(run: Path, dest: Path, name: str, force: bool) -> str | None:
    """Why ``run`` is not shipped as ``name`` into ``dest`` (one line), or None: ``name`` not a
    plain file name, a file the run lacks, or (without ``force``) shipped files already there."""
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", name):
        return f"--name {name!r}: expected a plain file name (letters, digits, '_', '.', '-'), e.g. drl_mtj_default_pcc"
    missing = [f for f in RUN_FILES if not (run / f).is_file()]
    if missing:
        return f"{run} is not a finished training run: it has no {', '.join(missing)}"
    existing = [str(f) for f in shipped_files(dest, name) if f.exists()]
    if existing and not force:
        return f"{', '.join(existing)} already shipped: pass --force to overwrite, or choose another --name"
    return None


def main(argv=None) -> int:
    """Ship the run (exit 0), or refuse with one line on stderr and exit 2, writing nothing."""
    ap = argparse.ArgumentParser(prog="ship_policy.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("run", help="a training run folder")
    ap.add_argument("--name", default="drl_mtj_default", help="the policy's file name, without .npz")
    ap.add_argument("--force", action="store_true", help="overwrite a policy already shipped under --name")
    args = ap.parse_args(argv)
    run, dest = Path(args.run), POLICIES
    problem = refusal(run, dest, args.name, args.force)
    if problem:
        print(f"{ap.prog}: error: {problem}", file=sys.stderr)
        return 2
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(run / "actor_best.npz", dest / f"{args.name}.npz")
    add_envelope(run, dest / f"{args.name}.npz")
    shutil.copyfile(run / "training.png", dest / f"{args.name}_training.png")
    cfg = json.loads((run / "config.json").read_text())
    summary = json.loads((run / "summary.json").read_text())
    command = (run / "command.txt").read_text().strip() if (run / "command.txt").exists() else "(not recorded)"
    evals = (run / "eval.csv").read_text().strip()
    trajectory = cfg["eval"].get("trajectory", "eq15")
    plant = cfg["env"].get("plant", "twin")
    if trajectory == "validation":
        what = (f"mean RMSE over the {cfg['eval'].get('paths', 6)} validation paths of the training path generator "
                f"(seed {cfg['env'].get('paths_seed', 0) + 1}) on the {plant} plant"
                + ("" if plant == "pcc" else
                   " (the robust family: nominal, late and noisy cameras, three randomized twins, the ranges' corners;"
                   " half the mean and half the worst run)" if cfg["eval"].get("family") == "robust" else
                   " (nominal and one randomized twin)"))
    else:
        what = f"{trajectory} RMSE on the nominal {'PCC plant' if plant == 'pcc' else 'twin'}"
    (dest / f"{args.name}.md").write_text(
        f"# `{args.name}.npz`\n\nThe best actor (lowest {what} among the evaluations during training) of "
        f"`{cfg['env'].get('robot', 'default')}`:\n\n```\n{command}\n```\n\nseed {cfg['seed']}; summary: "
        f"`{json.dumps(summary)}`.\n\n![training curves]({args.name}_training.png)\n\nConfig:\n\n```json\n"
        f"{json.dumps(cfg, indent=2)}\n```\n\nEvaluations ({what}, deterministic actor; mm):\n\n```\n{evals}\n```\n")
    print(f"wrote {dest / (args.name + '.npz')}, its curves and {dest / (args.name + '.md')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
