"""What a state-feedback gain schedule of the DRL-MTJ's form can reach: CMA-ES over the
actor network's weights, scored as the fixed baselines were tuned (issue 16, deliverable 3).

    .venv/bin/python training/schedule_bound.py --robot default --plant pcc [--evals 300] [--resume]
    OMP_NUM_THREADS=1 .venv/bin/python training/schedule_bound.py --robot default --plant twin --family robust \
        --observation scaled+history --paths 4 --val-paths 3 --evals 120   # issue 27's bound
    .venv/bin/python training/schedule_bound.py --summary [training/results/bound]   # the results' table

A diagnostic, not the product: it says how much better than the fixed baseline a schedule
s -> gains of this formulation can do on the training distribution, and so how much of that
DDPG leaves on the table. The formulation is the gain-tuning environment's
(``MTJGainTuningEnv(law="compliance", action_map="log_residual", observation=...)``): the
actor is the paper's network (``training.config.HIDDEN`` x ``LAYERS`` ReLU, tanh out) in NumPy, run
by ``control.drl.DRLGainTuner`` as any shipped actor; its action is a log-scale residual
around the plant's compliance baseline, so the all-zero output layer the search starts from
is the baseline itself.

Search: ``cma`` (sep-CMA-ES, diagonal covariance: the network has about 3,500 weights) from
the PyTorch default initialization of the hidden layers (seeded) and a zero output layer,
step ``--sigma``, ``--popsize`` candidates a generation. Cost of a candidate: the mean RMSE
over the training paths (``benchmark.training_paths`` with ``--seed``: the baselines'
training paths, cut to their first ``--window-s`` seconds) and plants (``tune_compliance.PlantSet``:
the PCC plant, or the nominal twin and ``--twins`` randomized ones (1), or with ``--family robust``
the robust family, ``tune_compliance.robust_family``: cameras late and noisy, ``--twins`` twins
of the training ranges (3) and the ranges' hardest corners, the plants a tuner that adapts to the
plant is for), a failed run costing
``tune_compliance.FAILURE_COST_M``. Validation, never searched on: ``--val-paths`` whole paths
of seed ``seed + 1`` on the plants of that seed (the baselines' validation set), for the
baseline and for the best candidate of every ``--val-every`` generations; the candidate with
the best validation cost, the start included, is the result. ``--fixed-only`` searches the output layer's biases
alone (full covariance): a constant action, i.e. the best fixed gains under the same cost and
map, which separates what scheduling buys from what retuning the baseline without its gain
margin (``tune_compliance``) buys; ``--start-from`` that result then searches a schedule
around those gains. ``--margin`` scores every candidate (training and validation) by
``tune_compliance.candidate_cost``, the baselines' own cost: the worse of the mean RMSE and
the mean over the first two paths on the first plant with every gain x1.5 (``ScaledGains``),
so a schedule must keep the baselines' gain margin; the record then holds the nominal
validation cost beside it.

The loop is the installed fixed baseline's (``--law-params installed``: its period, tendon
damping and friction compensation, which the actor file then carries as ``mtj_params``), or
the law's defaults (``generic``, the records before that option).

Writes ``--out``/bound_ROBOT_PLANT[_fixed|_from_fixed][_margin][_OBSERVATION][_robust][_installed].json (every
generation: costs, sigma, validation; resumable from its ``.pkl`` with ``--resume``, which
refuses a search saved with other options) and the ``.npz`` of the same name (the best actor,
a ``DRLGainTuner`` file), and prints a table with wall time and peak memory. With
``--margin`` the x1.5 runs of the training cost are on the same ``--window-s`` windows as the
nominal ones, those of the validation cost on whole paths (as the baselines' tuning did).
"""

from __future__ import annotations

import argparse
import json
import pickle
import resource
import sys
import time
from pathlib import Path

from training.threads import one_thread_by_default

if __name__ == "__main__":  # run as a script (not imported): before NumPy loads
    one_thread_by_default()

import numpy as np  # noqa: E402

from tdcr_twin.tasks.benchmark import training_paths  # noqa: E402
from tdcr_twin.control import FixedGains, ScaledGains  # noqa: E402
from tdcr_twin.control.baselines import compliance_gains  # noqa: E402
from tdcr_twin.control.drl import DRLGainTuner, save_actor  # noqa: E402
from tdcr_twin.envs.gain_tuning import OBSERVATIONS, MTJGainTuningEnv  # noqa: E402
from tdcr_twin.robot import load  # noqa: E402
from tdcr_twin.tasks.trajectories import Trajectory  # noqa: E402
from training.config import HIDDEN, LAYERS  # noqa: E402
from training.tune_compliance import PlantSet, margin_cost, set_cost  # noqa: E402



def window(traj: Trajectory, seconds: float | None) -> Trajectory:
    """The first ``seconds`` of ``traj`` (all of it if shorter or None)."""
    if seconds is None or seconds >= traj.duration_s:
        return traj
    return Trajectory(traj.name, float(seconds), traj.position, traj.velocity)


class ActorShape:
    """The actor's layers as one flat parameter vector: [(W (out, in), b (out,)), ...]."""

    def __init__(self, n_in: int, n_out: int = 9, hidden: int = HIDDEN, layers: int = LAYERS):
        sizes = [n_in] + [hidden] * layers + [n_out]
        self.shapes = list(zip(sizes[1:], sizes[:-1]))
        self.size = sum(o * i + o for o, i in self.shapes)

    def initial(self, rng: np.random.Generator) -> np.ndarray:
        """PyTorch's default Linear initialization (U(+-1/sqrt(fan_in))) for the hidden
        layers; the output layer zero, i.e. the baseline gains everywhere."""
        parts = []
        for k, (o, i) in enumerate(self.shapes):
            bound = 0.0 if k == len(self.shapes) - 1 else 1.0 / np.sqrt(i)
            parts += [rng.uniform(-bound, bound, o * i), rng.uniform(-bound, bound, o)]
        return np.concatenate(parts)

    def weights(self, x) -> list[tuple[np.ndarray, np.ndarray]]:
        x = np.asarray(x, dtype=float)
        if x.shape != (self.size,):
            raise ValueError(f"expected {self.size} parameters, got shape {x.shape}")
        out, k = [], 0
        for o, i in self.shapes:
            W = x[k:k + o * i].reshape(o, i)
            k += o * i
            out.append((W, x[k:k + o]))
            k += o
        return out


def plot(record: dict, path: Path) -> Path:
    """The search's training cost (best and median of each generation) and validation cost
    (every ``--val-every`` generations) against the baseline's."""
    from tdcr_twin.plots import subplots

    g = record["generations"]
    fig, ax = subplots(figsize=(7, 4))
    evals = [r["evals"] for r in g]
    ax.plot(evals, [r["best_m"] * 1e3 for r in g], label="training, best of generation")
    ax.plot(evals, [r["median_m"] * 1e3 for r in g], alpha=0.5, label="training, median of generation")
    v = [r for r in g if "validation_m" in r]
    ax.plot([r["evals"] for r in v], [r["validation_m"] * 1e3 for r in v], "o-", label="validation (whole paths)")
    ax.axhline(record["baseline"]["training_m"] * 1e3, color="C0", ls="--", lw=1, label="baseline, training")
    ax.axhline(record["baseline"]["validation_m"] * 1e3, color="C2", ls="--", lw=1, label="baseline, validation")
    ax.set_yscale("log")
    ax.set_xlabel("candidate evaluations")
    ax.set_ylabel("mean RMSE [mm]")
    ax.set_title(f"{record['robot']} on {record['plant']}: CMA-ES over {record['parameters']} actor parameters"
                 + (" (output biases only)" if record.get("fixed_only") else ""), fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return path


SUMMARY_HEADER = ["| arm | plant | search | evaluations | wall | baseline | start | best | change | nominal: baseline -> best |",
                  "|---|---|---|---|---|---|---|---|---|---|"]


def summary(folder: Path) -> list[str]:
    """A table line per search result in ``folder`` (markdown): arm, plant, search, evaluations,
    wall time, the baseline's and the best validation cost (the start counts as a candidate) and
    the change; for a ``--margin`` search these are margin costs, and the last column is the
    nominal validation cost of the baseline and of the result."""
    return SUMMARY_HEADER + [summary_line(json.loads(f.read_text()), f.stem) for f in sorted(folder.glob("bound_*.json"))]


def summary_line(r: dict, stem: str) -> str:
    """``summary``'s table line of one record (``stem``: its file name without the suffix)."""
    b, g = r["baseline"], r["generations"]
    from_start = b["start_validation_m"] <= r["best"]["validation_m"]
    best = b["start_validation_m"] if from_start else r["best"]["validation_m"]
    if r.get("start_from"):
        kind = f"schedule around {Path(r['start_from']).stem}"
    elif r.get("fixed_only") or stem.endswith("_fixed"):  # (the first records had no fixed_only key)
        kind = "output biases (fixed gains)"
    else:
        kind = "schedule (whole actor)"
    if r.get("observation", "scaled") != "scaled":
        kind += f", {r['observation']} observation"
    if r.get("family", "nominal") != "nominal":
        kind += f", {r['family']} family"
    if r.get("law_params", "generic") != "generic":
        kind += f", {r['law_params']} law parameters"
    if r.get("margin"):
        kind += ", with gain margin"
        base_nom = b["validation_nominal_m"]
        best_nom = b["start_validation_nominal_m"] if from_start else r["best"]["validation_nominal_m"]
    else:
        base_nom, best_nom = b["validation_m"], best
    return (f"| {r['robot']} | {r['plant']} | {kind} | {r['evals']} | {g[-1]['t_s'] if g else 0:.0f} s | "
            f"{b['validation_m'] * 1e3:.2f} mm | {b['start_validation_m'] * 1e3:.2f} mm | {best * 1e3:.2f} mm | "
            f"{100 * (best / b['validation_m'] - 1):+.0f} % | {base_nom * 1e3:.2f} -> {best_nom * 1e3:.2f} mm |")


def main(argv=None) -> int:
    import cma

    if argv is None:
        argv = sys.argv[1:]
    if argv[:1] == ["--summary"]:  # the table of the results in a folder
        print("\n".join(summary(Path(argv[1] if len(argv) > 1 else "training/results/bound"))))
        return 0

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robot", default="default", help="preset name or robot TOML file")
    ap.add_argument("--plant", choices=("pcc", "twin"), required=True)
    ap.add_argument("--observation", choices=OBSERVATIONS, default="scaled", help="the environment's observation")
    ap.add_argument("--law-params", choices=("installed", "generic"), default="installed",
                    help="the compliance law's parameters: the installed fixed baseline's (its period, tendon damping "
                         "and friction compensation) or the law's defaults (the records before this option)")
    ap.add_argument("--max-level-step", type=float, help="the environment's max_level_step (default: none)")
    ap.add_argument("--start-from", metavar="NPZ",
                    help="start with the output biases of this search result (e.g. a --fixed-only one)")
    ap.add_argument("--fixed-only", action="store_true",
                    help="search the output layer's 9 biases only: the best fixed gains of the same cost and map")
    ap.add_argument("--margin", action="store_true",
                    help="score with the baselines' gain margin (the worse of nominal and every gain x1.5)")
    ap.add_argument("--family", choices=("nominal", "robust"), default="nominal",
                    help="the twin plants: the nominal twin and --twins randomized ones, or the robust family "
                         "(tune_compliance.robust_family: cameras late and noisy, --twins twins, the ranges' corners)")
    ap.add_argument("--twins", type=int, help="randomized twins of the family (default: 1 nominal, 3 robust)")
    ap.add_argument("--seed", type=int, default=0, help="training paths, twins and initialization (validation: seed + 1)")
    ap.add_argument("--paths", type=int, default=6, help="training paths")
    ap.add_argument("--window-s", type=float, default=10.0, help="training paths cut to this length [s] (0: whole)")
    ap.add_argument("--val-paths", type=int, default=6, help="validation paths (whole)")
    ap.add_argument("--evals", type=int, default=300, help="candidate evaluations (budget)")
    ap.add_argument("--popsize", type=int, default=10)
    ap.add_argument("--sigma", type=float, default=0.05, help="initial CMA-ES step on the weights")
    ap.add_argument("--val-every", type=int, default=3, help="validate the best candidate every N generations")
    ap.add_argument("--out", default="training/results/bound")
    ap.add_argument("--resume", action="store_true", help="continue the search saved in --out")
    args = ap.parse_args(argv)
    for name in ("paths", "val_paths", "evals", "popsize", "val_every"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be >= 1")
    if not (args.sigma > 0 and args.window_s >= 0):
        ap.error("--sigma must be > 0 and --window-s >= 0")
    if args.twins is None:
        args.twins = 3 if args.family == "robust" else 1
    if args.twins < 0 or (args.family == "robust" and args.plant != "twin"):
        ap.error("--twins must be >= 0, and --family robust needs --plant twin")
    t_start = time.perf_counter()
    robot = load(args.robot)
    env = MTJGainTuningEnv(robot, args.plant, randomize=False, law="compliance", action_map="log_residual",
                           observation=args.observation, max_level_step=args.max_level_step, law_params=args.law_params)
    params = env.params  # the loop the baseline's gains run in: its period, damping and friction terms
    actor_config = {**env.actor_config(), "plant": args.plant,
                    "gain_base": compliance_gains(robot.name, args.plant).as_vector().tolist()}
    shape = ActorShape(len(actor_config["obs_scale"]))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    suffix = ("_fixed" if args.fixed_only else ("_from_fixed" if args.start_from else "")) + ("_margin" if args.margin else "")
    if args.observation != "scaled":
        suffix += "_" + args.observation.replace("+", "_")
    if args.family != "nominal":
        suffix += "_" + args.family
    if args.law_params != "generic":
        suffix += "_" + args.law_params
    stem = out / f"bound_{robot.name}_{args.plant}{suffix}"
    print(f"drawing {args.paths} training and {args.val_paths} validation paths ...", file=sys.stderr, flush=True)
    train = [window(p, args.window_s or None) for p in training_paths(robot, np.random.default_rng(args.seed), args.paths)]
    val = training_paths(robot, np.random.default_rng(args.seed + 1), args.val_paths)
    plants, val_plants = (PlantSet(robot, args.plant, args.twins, seed, args.family, dt_s=params.dt_s)
                          for seed in (args.seed, args.seed + 1))

    x0 = shape.initial(np.random.default_rng(args.seed))
    if args.start_from:  # the constant action of an earlier result: a schedule around the best fixed gains
        try:
            x0[-9:] = DRLGainTuner.load(args.start_from).weights[-1][1]
        except (ValueError, OSError) as exc:
            ap.error(f"--start-from: {exc}")

    def full(z):  # the searched coordinates -> all the network's parameters
        return np.r_[x0[:-9], z] if args.fixed_only else z

    def tuner(z):
        return DRLGainTuner(shape.weights(full(z)), actor_config)

    def baseline():
        return FixedGains(compliance_gains(robot.name, args.plant))

    def costs(make, paths, plant_set) -> tuple[float, float]:
        """(search cost, mean RMSE) of the tuner ``make()`` builds: the mean RMSE over paths x
        plants (``tune_compliance.set_cost``) and, with ``--margin``, the worse of it and the
        x1.5 runs (``tune_compliance.candidate_cost``, from the same runs)."""
        nominal = set_cost(robot, params, lambda k: make(), plant_set, paths)
        if not args.margin:
            return nominal, nominal
        return max(nominal, margin_cost(robot, params, lambda k: ScaledGains(make(), k), plant_set, paths)), nominal

    def cost(make, paths, plant_set) -> float:
        return costs(make, paths, plant_set)[0]

    if args.resume and stem.with_suffix(".pkl").exists():
        state = pickle.loads(stem.with_suffix(".pkl").read_bytes())
        es, record = state["es"], state["record"]
        differ = [k for k, v in (("start_from", args.start_from), ("observation", args.observation),
                                 ("family", args.family), ("twins", args.twins), ("law_params", args.law_params),
                                 ("margin", args.margin), ("fixed_only", args.fixed_only)) if record.get(k) != v]
        if differ:
            ap.error(f"--resume: the search saved in {stem.with_suffix('.pkl')} was run with other "
                     + ", ".join(f"{k} ({record.get(k)!r})" for k in differ))
        print(f"resumed after {record['evals']} evaluations", file=sys.stderr)
    else:
        z0 = x0[-9:] if args.fixed_only else x0
        es = cma.CMAEvolutionStrategy(z0, args.sigma, {"popsize": args.popsize, "CMA_diagonal": not args.fixed_only,
                                                       "seed": args.seed + 1, "verbose": -9})
        base_train = cost(baseline, train, plants)
        zero_train = cost(lambda: tuner(z0), train, plants)  # the baseline's, unless --start-from
        (base_val, base_nom), (zero_val, zero_nom) = (costs(make, val, val_plants) for make in (baseline, lambda: tuner(z0)))
        margin = {}
        if args.margin:  # the search selects on the margin cost; the table reports the nominal one beside it
            margin = {"validation_nominal_m": base_nom, "start_validation_nominal_m": zero_nom}
        record = {"command": "python training/schedule_bound.py " + " ".join(argv),
                  "robot": robot.name, "plant": args.plant, "observation": args.observation,
                  "family": args.family, "twins": args.twins, "law_params": args.law_params,
                  "parameters": 9 if args.fixed_only else shape.size, "fixed_only": args.fixed_only,
                  "start_from": args.start_from, "margin": args.margin,
                  "training_paths": [p.name for p in train], "validation_paths": [p.name for p in val],
                  "baseline": {"training_m": base_train, "validation_m": base_val, "start_training_m": zero_train,
                               "start_validation_m": zero_val, **margin},
                  "generations": [], "evals": 0,
                  "best": {"generation": 0, "training_m": zero_train, "validation_m": zero_val,  # the start is a candidate
                           **({"validation_nominal_m": margin["start_validation_nominal_m"]} if margin else {})}}
        save_actor(stem.with_suffix(".npz"), shape.weights(full(z0)),
                   {**actor_config, "provenance": record["command"], "search": "start"})
        print(f"baseline: training {base_train * 1e3:.2f} mm, validation {base_val * 1e3:.2f} mm "
              f"(start of the search: {zero_val * 1e3:.2f} mm); {shape.size} parameters", file=sys.stderr, flush=True)

    def save():
        tmp = stem.with_suffix(".tmp")
        tmp.write_text(json.dumps(record, indent=1))
        tmp.replace(stem.with_suffix(".json"))
        stem.with_suffix(".pkl").write_bytes(pickle.dumps({"es": es, "record": record}))

    while record["evals"] < args.evals:
        xs = es.ask()
        fs = [cost(lambda x=x: tuner(x), train, plants) for x in xs]
        es.tell(xs, fs)
        record["evals"] += len(xs)
        gen = {"generation": len(record["generations"]) + 1, "evals": record["evals"], "best_m": min(fs),
               "median_m": float(np.median(fs)), "sigma": float(es.sigma), "t_s": time.perf_counter() - t_start}
        if gen["generation"] % args.val_every == 0 or record["evals"] >= args.evals:
            x_best = xs[int(np.argmin(fs))]
            gen["validation_m"], val_nominal = costs(lambda: tuner(x_best), val, val_plants)
            if gen["validation_m"] < record["best"]["validation_m"]:
                record["best"] = {"generation": gen["generation"], "training_m": min(fs),
                                  "validation_m": gen["validation_m"]}
                if args.margin:
                    record["best"]["validation_nominal_m"] = val_nominal
                save_actor(stem.with_suffix(".npz"), shape.weights(full(x_best)),
                           {**actor_config, "provenance": record["command"], "search": "sep-CMA-ES"})
        record["generations"].append(gen)
        save()
        print(f"gen {gen['generation']:3d}  evals {record['evals']:4d}  best {gen['best_m'] * 1e3:6.2f} mm  median "
              f"{gen['median_m'] * 1e3:6.2f} mm  sigma {gen['sigma']:.3f}"
              + (f"  validation {gen['validation_m'] * 1e3:6.2f} mm" if "validation_m" in gen else "")
              + f"  {gen['t_s']:6.0f} s", file=sys.stderr, flush=True)
    b, best = record["baseline"], record["best"]
    plot(record, stem.with_suffix(".png"))
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    wall = time.perf_counter() - t_start
    gain = 100 * (1 - best["validation_m"] / b["validation_m"])
    print(f"{'arm':<8} {'plant':<5} {'evals':>5}  {'baseline train/val':>19}  {'schedule train/val':>19}  "
          f"{'val gain':>8}  {'wall':>6}  {'peak':>7}")
    print(f"{robot.name:<8} {args.plant:<5} {record['evals']:5d}  {b['training_m'] * 1e3:7.2f} / {b['validation_m'] * 1e3:5.2f} mm"
          f"  {best['training_m'] * 1e3:7.2f} / {best['validation_m'] * 1e3:5.2f} mm  {gain:7.1f}%  {wall:5.0f}s  {peak:5.0f}MiB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
