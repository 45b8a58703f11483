"""Ship a run's best actor as the default DRL-MTJ policy of a robot (and plant).

    .venv/bin/python training/ship_policy.py runs/ddpg [--name drl_mtj_default]
    .venv/bin/python training/ship_policy.py runs/ddpg_pcc --name drl_mtj_default_pcc   # the PCC plant's

``control.baselines.shipped_policy(robot, plant)`` takes ``drl_mtj_ROBOT_PLANT.npz`` for that
plant where it exists, else ``drl_mtj_ROBOT.npz``.

Copies ``actor_best.npz`` to ``tdcr_twin/policies/NAME.npz`` and ``training.png`` to
``NAME_training.png``, and writes ``NAME.md``: the command and seed, the config, the
training summary and the evaluations along the way.
"""

import argparse
import json
import shutil
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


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


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", help="a training run folder")
    ap.add_argument("--name", default="drl_mtj_default")
    args = ap.parse_args()
    run = Path(args.run)
    dest = ROOT / "tdcr_twin" / "policies"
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
                + (" (nominal and one randomized twin)" if plant != "pcc" else ""))
    else:
        what = f"{trajectory} RMSE on the nominal {'PCC plant' if plant == 'pcc' else 'twin'}"
    (dest / f"{args.name}.md").write_text(
        f"# `{args.name}.npz`\n\nThe best actor (lowest {what} among the evaluations during training) of "
        f"`{cfg['env'].get('robot', 'default')}`:\n\n```\n{command}\n```\n\nseed {cfg['seed']}; summary: "
        f"`{json.dumps(summary)}`.\n\n![training curves]({args.name}_training.png)\n\nConfig:\n\n```json\n"
        f"{json.dumps(cfg, indent=2)}\n```\n\nEvaluations ({what}, deterministic actor; mm):\n\n```\n{evals}\n```\n")
    print(f"wrote {dest / (args.name + '.npz')}, its curves and {dest / (args.name + '.md')}")


if __name__ == "__main__":
    main()
