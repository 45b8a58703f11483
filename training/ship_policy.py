"""Ship a run's best actor as the default DRL-MTJ policy of a robot (and plant).

    .venv/bin/python training/ship_policy.py runs/ddpg [--name drl_mtj_default] [--force]
    .venv/bin/python training/ship_policy.py runs/ddpg_pcc --name drl_mtj_default_pcc --force   # the PCC plant's

``control.baselines.shipped_policy(robot, plant)`` takes ``drl_mtj_ROBOT_PLANT.npz`` for that
plant where it exists, else ``drl_mtj_ROBOT.npz``.

Copies ``actor_best.npz`` to ``tdcr_twin/policies/NAME.npz`` and ``training.png`` to
``NAME_training.png``, and writes ``NAME.md``: the command and seed, the config, the
training summary and the evaluations along the way.

``--bound RECORD.json`` ships a direct search's result instead (``training/schedule_bound.py``:
the ``.npz`` beside its record, the best actor on the search's validation plants, the start
counted as a candidate): its search curve as ``NAME_training.png``, and ``NAME.md`` with the
search's command, its table row and every validation along the way. A ``training/tension_bound.py``
record ships the same way: its actor (the gains in the loop with the chosen tension term), its
picture and its table of candidates and validation plants.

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


def bound_refusal(record: Path, dest: Path, name: str, force: bool) -> str | None:
    """Why a direct search's result is not shipped (one line), or None (as ``refusal``)."""
    if not (record.is_file() and record.with_suffix(".npz").is_file()):
        return f"{record} is not a direct search's record with its actor ({record.with_suffix('.npz').name} beside it)"
    existing = [str(f) for f in shipped_files(dest, name) if f.exists()]
    if existing and not force:
        return f"{', '.join(existing)} already shipped: pass --force to overwrite, or choose another --name"
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", name):
        return f"--name {name!r}: expected a plain file name (letters, digits, '_', '.', '-'), e.g. drl_mtj_default_pcc"
    return None


def ship_tension_bound(record: dict, record_path: Path, dest: Path, name: str) -> None:
    """Ship a ``tension_bound.py`` result: its actor, its picture and its notes."""
    import numpy as np

    from training.tension_bound import plot

    shutil.copyfile(record_path.with_suffix(".npz"), dest / f"{name}.npz")
    best, installed = record["best"], record["candidates"][0]
    lines = ["| candidate | training [mm] | validation [mm] |", "|---|---|---|"]
    for c in record["candidates"]:
        what = "installed loop (no adaptation)" if c["rate_per_s"] is None else \
            f"rho {c['rate_per_s']:g} /s, s0 {c['vibration_mm_s']:g} mm/s"
        val = f"{c['validation_m'] * 1e3:.2f}" if "validation_m" in c else ""
        lines.append(f"| {what} | {c['training_m'] * 1e3:.2f} | {val} |")
        if c["rate_per_s"] == best["rate_per_s"] and c["vibration_mm_s"] == best["vibration_mm_s"]:
            chosen = c
    plot(record, chosen, dest / f"{name}_training.png")
    plants = ["| validation plant | installed loop | result |", "|---|---|---|"] + [
        f"| {p} | {np.mean(a) * 1e3:.2f} | {np.mean(b) * 1e3:.2f} |"
        for p, a, b in zip(record["validation_plants"], installed["validation_runs_m"], chosen["validation_runs_m"])]
    what = ("the installed loop: no adaptation beat it on the validation plants" if best["rate_per_s"] is None else
            f"the tendon damping adaptation with rho {best['rate_per_s']:g} /s and s0 {best['vibration_mm_s']:g} mm/s "
            f"(ceiling {record['max_damping_n_s_m']:g} N s/m, from the installed {record['installed_damping_n_s_m']:g})")
    (dest / f"{name}.md").write_text(
        f"# `{name}.npz`\n\nThe DRL-MTJ actor of `{record['robot']}` on the twin: the gains of the history-observation "
        f"bound's best actor (`training/schedule_bound.py --family robust --observation scaled+history`: no searched "
        f"schedule beat the installed fixed gains on the validation plants, so its output is the zero residual) in "
        f"the installed loop with {what}, chosen on the validation plants and paths by:\n\n```\n{record['command']}"
        f"\n```\n\n" + "\n".join(lines) + "\n\n![validation per plant]" + f"({name}_training.png)\n\n"
        + "\n".join(plants) + "\n")


def ship_bound(record_path: Path, dest: Path, name: str) -> None:
    """Ship a ``schedule_bound.py`` result (or a ``tension_bound.py`` one): its actor, its
    search curve and its notes."""
    from training.schedule_bound import SUMMARY_HEADER, plot, summary_line

    record = json.loads(record_path.read_text())
    dest.mkdir(parents=True, exist_ok=True)
    if "candidates" in record:
        return ship_tension_bound(record, record_path, dest, name)
    shutil.copyfile(record_path.with_suffix(".npz"), dest / f"{name}.npz")
    plot(record, dest / f"{name}_training.png")
    b, best = record["baseline"], record["best"]
    start = best.get("generation", 0) == 0
    row = summary_line(record, record_path.stem)
    validations = "\n".join(f"generation {g['generation']:3d}, {g['evals']:4d} evaluations: "
                             f"{g['validation_m'] * 1e3:.2f} mm" for g in record["generations"] if "validation_m" in g)
    verdict = ("No searched candidate beat the start on the validation plants, so this actor is the start: its "
               "output is the zero residual, i.e. the arm's installed fixed gains in the installed loop."
               if start else f"The candidate of generation {best['generation']} was the best on the validation plants.")
    (dest / f"{name}.md").write_text(
        f"# `{name}.npz`\n\nThe best actor of a direct search (sep-CMA-ES over the actor's weights, "
        f"`training/schedule_bound.py`) on `{record['robot']}`'s {record.get('family', 'nominal')} family of the "
        f"{record['plant']} plant, selected on the validation plants and paths (validation cost {best['validation_m'] * 1e3:.2f} mm "
        f"against the installed fixed gains' {b['validation_m'] * 1e3:.2f} mm). {verdict}\n\n```\n{record['command']}\n```\n\n"
        f"({record['evals']} evaluations were run)\n\n"
        + "\n".join(SUMMARY_HEADER) + f"\n{row}\n\n![search curve]({name}_training.png)\n\n"
        f"Validations along the way (the best candidate of the generation):\n\n```\n{validations}\n```\n")


def main(argv=None) -> int:
    """Ship the run (exit 0), or refuse with one line on stderr and exit 2, writing nothing."""
    ap = argparse.ArgumentParser(prog="ship_policy.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("run", nargs="?", help="a training run folder")
    ap.add_argument("--bound", metavar="RECORD", help="ship a direct search's result (schedule_bound.py's .json) instead")
    ap.add_argument("--name", default="drl_mtj_default", help="the policy's file name, without .npz")
    ap.add_argument("--force", action="store_true", help="overwrite a policy already shipped under --name")
    args = ap.parse_args(argv)
    if (args.run is None) == (args.bound is None):
        print(f"{ap.prog}: error: give a training run folder or --bound RECORD, one of them", file=sys.stderr)
        return 2
    if args.bound:
        problem = bound_refusal(Path(args.bound), POLICIES, args.name, args.force)
        if problem:
            print(f"{ap.prog}: error: {problem}", file=sys.stderr)
            return 2
        ship_bound(Path(args.bound), POLICIES, args.name)
        print(f"wrote {POLICIES / (args.name + '.npz')}, its search curve and {POLICIES / (args.name + '.md')}")
        return 0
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
