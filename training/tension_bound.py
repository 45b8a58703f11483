"""The bound of the term beside the gains (issue 27, deliverable 3): the compliance law's tendon
damping adaptation (``MTJParams.tendon_damping_adaptation_per_s``), searched on the robust
family, scored on validation plants.

    OMP_NUM_THREADS=1 .venv/bin/python training/tension_bound.py --robot default [--rates 1,2,4]
        [--vibrations 3,4,5] [--out training/results/tension_bound]

The room (``training/gain_room.py --knobs gains+tension``) says where knowing the plant pays on
these plants: one under-damped twin with tendon friction and a late camera wants four times the
installed tendon damping, which costs the others about 30 %. The adaptation raises the damping
only where the arm vibrates at a hold. Its two parameters, the rate rho [1/s] and the vibration
s0 [mm/s] it holds the arm to, are searched on a grid (``--rates`` x ``--vibrations``), each
candidate the installed fixed baseline (gains and loop; with ``--actor``, that actor's gains in
the installed loop) with the adaptation on, up to ``--max-damping``. Training cost: the mean run cost (``tune_compliance.run_outcome``) over
``--paths`` training paths (seed ``--seed``) on the robust family of that seed
(``tune_compliance.robust_family``, ``--twins`` twins) and ``--outside`` twins outside the
training ranges (``evaluation.held_out_draws`` of ``TRAINING_OUTSIDE_SEED``, cameras 0-120 ms
late). The ``--validate`` best candidates and the installed loop (the adaptation off) then run
on the room's plants and paths (``gain_room.plants``: the validation family of seed + 1 and its
outside twins, ``--val-paths`` paths of seed + 1); the candidate with the lowest validation cost,
the installed loop included, is the result (with ``--actor`` the installed fixed gains are
validated too, for comparison). Nothing here sees eq. 15, eq. 17 or a benchmark path.

Writes ``--out``/tension_bound_ROBOT.json (every candidate's training cost, the validation
runs per plant), tension_bound_ROBOT.png (the validation cost per plant, installed against the
result) and tension_bound_ROBOT.npz: the result as a DRL-MTJ actor file, the gains of
``--actor`` (a ``schedule_bound.py`` result; default: the zero residual, i.e. the installed
fixed gains, which is what the history-observation bound found best) in the installed loop with
the chosen adaptation (its ``mtj_params``), for ``ship_policy.py --bound``. Prints the table
with wall time and peak memory.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from dataclasses import replace
from pathlib import Path

from training.threads import one_thread_by_default

if __name__ == "__main__":  # run as a script (not imported): before NumPy loads
    one_thread_by_default()

import numpy as np  # noqa: E402

from tdcr_twin.control.baselines import make_controller  # noqa: E402
from tdcr_twin.robot import load  # noqa: E402
from tdcr_twin.sim.model import ModelOptions  # noqa: E402
from tdcr_twin.sim.twin import Twin  # noqa: E402
from tdcr_twin.tasks.benchmark import training_paths  # noqa: E402
from tdcr_twin.tasks.camera import CameraModel  # noqa: E402
from tdcr_twin.tasks.evaluation import held_out_draws  # noqa: E402
from tdcr_twin.tasks.plants import PlantVariant  # noqa: E402
from training import gain_room  # noqa: E402
from training.tune_compliance import robust_family, run_outcome  # noqa: E402

TRAINING_OUTSIDE_SEED = gain_room.OUTSIDE_SEED - 1  # the training family's outside twins: not the room's


def training_plants(robot, seed: int, twins: int, outside: int) -> list[PlantVariant]:
    """The robust family of ``seed`` and ``outside`` twins outside the training ranges."""
    family = robust_family(robot, twins, seed)
    rng = np.random.default_rng([TRAINING_OUTSIDE_SEED, 1])
    for k, drawn in enumerate(held_out_draws(robot.n_tendons, outside, seed=TRAINING_OUTSIDE_SEED)):
        family.append(PlantVariant(f"outside {k}", camera=CameraModel(latency_s=float(rng.uniform(0.0, 0.12)),
                                                                       jitter_s=0.01, fps=30.0, noise_m=0.0005),
                                   twin_parameters=drawn, seed=TRAINING_OUTSIDE_SEED + k))
    return family


def adapted(params, rate_per_s: float | None, vibration_mm_s: float | None, max_damping: float):
    """The installed loop ``params`` with the adaptation (rate None: off, as installed)."""
    if rate_per_s is None:
        return params
    return replace(params, tendon_damping_adaptation_per_s=float(rate_per_s),
                   tendon_damping_vibration_m_s=float(vibration_mm_s) * 1e-3, tendon_damping_max_n_s_m=max_damping)


def runs(robot, params, tuner, plants, paths) -> list[list[float]]:
    """Run costs [m] per plant (rows) and path (columns), each on a fresh plant."""
    twin = Twin(robot, ModelOptions().for_period(params.dt_s))
    return [[run_outcome(robot, params, tuner, v.make(robot, "twin", dt_s=params.dt_s, twin=twin), p)[0] for p in paths]
            for v in plants]


def write_actor(path: Path, robot, params, actor: str | None) -> None:
    """``actor``'s weights (None: the zero residual of the scaled observation) with the loop
    ``params`` as its ``mtj_params``."""
    from tdcr_twin.control.baselines import law_overrides
    from tdcr_twin.control.drl import DRLGainTuner, save_actor
    from tdcr_twin.envs.gain_tuning import MTJGainTuningEnv

    if actor is None:
        env = MTJGainTuningEnv(robot, "twin", randomize=False, law="compliance", action_map="log_residual",
                               observation="scaled", reference="training", law_params="installed")
        config = env.actor_config()
        n_in = len(config["obs_scale"])
        weights = [(np.zeros((4, n_in)), np.zeros(4)), (np.zeros((9, 4)), np.zeros(9))]
    else:
        tuner = DRLGainTuner.load(actor)
        config = {k: v for k, v in tuner.config.items() if k not in ("format", "layers")}
        weights = tuner.weights
    save_actor(path, weights, {**config, "mtj_params": law_overrides(params),
                               "provenance": f"training/tension_bound.py (gains: {actor or 'the zero residual'})"})


def plot(record: dict, best: dict, path: Path) -> None:
    """Validation cost per plant: the installed loop against the result."""
    from tdcr_twin.plots import subplots

    installed = record["candidates"][0]
    names = record["validation_plants"]
    fig, ax = subplots(figsize=(9, 4), constrained_layout=True)
    x = np.arange(len(names))
    for k, (label, c) in enumerate((("installed loop", installed), ("with the adaptation" if best is not installed
                                                                     else "result (the installed loop)", best))):
        ax.bar(x + (k - 0.5) * 0.4, [np.mean(r) * 1e3 for r in c["validation_runs_m"]], width=0.4, label=label)
    ax.set_xticks(x, names, rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("validation cost [mm]")
    ax.set_title(f"`{record['robot']}`: tendon damping adaptation, validation plants and paths", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    fig.savefig(path, dpi=110)


def positive_list(ap, text: str, name: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        values = []
    if not values or not all(np.isfinite(v) and v > 0 for v in values):
        ap.error(f"{name} takes numbers > 0, comma-separated; got {text!r}")
    return values


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robot", default="default", help="preset name or robot TOML file")
    ap.add_argument("--rates", default="1,2,4", help="adaptation rates rho [1/s], comma-separated")
    ap.add_argument("--vibrations", default="3,4,5", help="vibrations s0 [mm/s], comma-separated")
    ap.add_argument("--max-damping", type=float, default=1000.0, help="the adapted damping's ceiling [N s/m]")
    ap.add_argument("--seed", type=int, default=0, help="training paths and family (validation: seed + 1)")
    ap.add_argument("--paths", type=int, default=4, help="training paths")
    ap.add_argument("--twins", type=int, default=3, help="twins of the training ranges in each family")
    ap.add_argument("--outside", type=int, default=2, help="twins outside the ranges in each family")
    ap.add_argument("--val-paths", type=int, default=3, help="validation paths")
    ap.add_argument("--validate", type=int, default=2, help="best candidates run on the validation plants")
    ap.add_argument("--actor", help="the gains' actor file (a schedule_bound.py result; default: the zero residual)")
    ap.add_argument("--out", default="training/results/tension_bound", help="output folder")
    args = ap.parse_args(argv)
    rates, vibrations = positive_list(ap, args.rates, "--rates"), positive_list(ap, args.vibrations, "--vibrations")
    for name in ("paths", "val_paths", "validate"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be >= 1")
    if args.twins < 0 or args.outside < 0 or not args.max_damping > 0:
        ap.error("--twins and --outside must be >= 0, --max-damping > 0")
    if args.actor:
        from tdcr_twin.control.drl import DRLGainTuner

        try:
            DRLGainTuner.load(args.actor)
        except ValueError as exc:
            ap.error(f"--actor: {exc}")
    t0 = time.perf_counter()
    robot = load(args.robot)
    fixed, params = make_controller("fixed", robot.name, "twin")
    tuner = fixed
    if args.actor:  # its gains, in the same loop (make_controller's drl path without the shipped file)
        tuner, _ = make_controller("drl", robot.name, "twin", policy=args.actor)
    if not params.tendon_damping_n_s_m > 0 or args.max_damping < params.tendon_damping_n_s_m:
        print(f"error: the installed loop's tendon damping ({params.tendon_damping_n_s_m} N s/m) must be > 0 and at most "
              f"--max-damping", file=sys.stderr)
        return 2
    print(f"drawing {args.paths} training and {args.val_paths} validation paths ...", file=sys.stderr, flush=True)
    train = training_paths(robot, np.random.default_rng(args.seed), args.paths)
    val = training_paths(robot, np.random.default_rng(args.seed + 1), args.val_paths)
    plants = training_plants(robot, args.seed, args.twins, args.outside)
    val_plants = gain_room.plants(robot, argparse.Namespace(seed=args.seed, twins=args.twins, outside=args.outside))
    candidates = [(None, None)] + [(r, v) for r in rates for v in vibrations]
    record = {"command": "python training/tension_bound.py " + " ".join(sys.argv[1:] if argv is None else argv),
              "robot": robot.name, "installed_damping_n_s_m": params.tendon_damping_n_s_m,
              "max_damping_n_s_m": args.max_damping, "training_paths": [p.name for p in train],
              "validation_paths": [p.name for p in val], "training_plants": [v.name for v in plants],
              "validation_plants": [v.name for v in val_plants], "candidates": []}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"tension_bound_{robot.name}.json"
    for rate, vib in candidates:
        costs = runs(robot, adapted(params, rate, vib, args.max_damping), tuner, plants, train)
        record["candidates"].append({"rate_per_s": rate, "vibration_mm_s": vib, "training_m": float(np.mean(costs)),
                                     "training_runs_m": costs})
        path.write_text(json.dumps(record, indent=1))
        print(f"rate {rate} /s, vibration {vib} mm/s: training {np.mean(costs) * 1e3:.2f} mm "
              f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)
    ranked = sorted(record["candidates"][1:], key=lambda c: c["training_m"])[:args.validate]
    for c in [record["candidates"][0]] + ranked:
        costs = runs(robot, adapted(params, c["rate_per_s"], c["vibration_mm_s"], args.max_damping), tuner,
                     val_plants, val)
        c["validation_m"], c["validation_runs_m"] = float(np.mean(costs)), costs
        path.write_text(json.dumps(record, indent=1))
    if args.actor:  # the installed fixed gains too: what the actor's gains are against
        costs = runs(robot, params, fixed, val_plants, val)
        record["fixed_validation_m"], record["fixed_validation_runs_m"] = float(np.mean(costs)), costs
    validated = [c for c in record["candidates"] if "validation_m" in c]
    best = min(validated, key=lambda c: c["validation_m"])
    record["best"] = {"rate_per_s": best["rate_per_s"], "vibration_mm_s": best["vibration_mm_s"],
                      "validation_m": best["validation_m"]}
    path.write_text(json.dumps(record, indent=1))
    installed = record["candidates"][0]
    write_actor(path.with_suffix(".npz"), robot, adapted(params, best["rate_per_s"], best["vibration_mm_s"],
                                                         args.max_damping), args.actor)
    plot(record, best, path.with_suffix(".png"))
    print(f"{'candidate':<34} {'training':>9} {'validation':>10}")
    for c in record["candidates"]:
        name = "installed (no adaptation)" if c["rate_per_s"] is None else \
            f"rho {c['rate_per_s']:g} /s, s0 {c['vibration_mm_s']:g} mm/s"
        v = f"{c['validation_m'] * 1e3:8.2f} mm" if "validation_m" in c else ""
        print(f"{name:<34} {c['training_m'] * 1e3:6.2f} mm {v:>10}")
    if args.actor:
        print(f"{'installed fixed gains':<34} {'':>9} {record['fixed_validation_m'] * 1e3:8.2f} mm")
    print("per validation plant [mm], installed -> best:")
    for i, name in enumerate(record["validation_plants"]):
        print(f"  {name:<28} {np.mean(installed['validation_runs_m'][i]) * 1e3:7.2f} -> "
              f"{np.mean(best['validation_runs_m'][i]) * 1e3:7.2f}")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"best: {'installed' if best is installed else record['best']}; wall {time.perf_counter() - t0:.0f} s, "
          f"peak {peak:.0f} MiB; wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
