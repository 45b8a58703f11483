"""Per-plant tuning of the compliance law's baselines, fixed gains and Fuzzy-MTJ, on the
training path generator (issue 15, deliverable 5).

    .venv/bin/python training/tune_compliance.py --robot default --plant twin [--seed 0] [--install]

Training set: ``benchmark.training_paths(robot, default_rng(seed), --paths)`` (minimum-jerk
moves between workspace targets, with and without 5-20 rad/s ripples, slow loops; never
eq. 15, eq. 17 or a benchmark path). Plants: ``pcc``, the PCC plant; ``twin``, the nominal
twin and ``--twins`` randomized ones (``Twin.randomize`` with ``default_rng([seed, k])``,
the gain-tuning environment's friction, damping, stiffness and mass ranges). Validation,
never searched on: ``--val-paths`` paths of seed ``seed + 1`` on the same plants (twins of
their own seeds); it picks the fixed gains among the search's best and runner-up on the
training set and its starting point (the grid's best), and is what the summary reports.

Cost of a candidate (metres): the mean, over every path and plant, of the run's RMSE of the
tip-error norm (eq. 16), where a run that diverged or saturated (``evaluation.track``'s
verdict) costs ``FAILURE_COST_M`` and a pre-roll that timed out (the tip never settled at
the path's first point: on a twin with tendon friction it can hunt around it for longer
than the 20 s pre-roll) adds its final distance (``run_cost``); the worse of that and the
same mean over the first ``MARGIN_PATHS`` paths, on the first plant only (the PCC plant or
the nominal twin), with every gain ``GAIN_MARGIN`` times larger (a gain margin: a
quasi-static plant alone rewards gains at its stability edge).

``--period S`` runs the law at that control period (``MTJParams.dt_s``; the twins' timestep
then divides it, ``ModelOptions.for_period``), ``--preview S`` with that reference preview
(``MTJParams.reference_preview_s``) and ``--highpass S`` with that high-pass on the tendon
damping (``MTJParams.tendon_damping_highpass_s``) and ``--friction-comp N`` with that friction
compensation (``MTJParams.friction_compensation_n``) and ``--friction-adapt G`` with that
friction adaptation (``MTJParams.friction_adaptation_n_m_s``, also with ``--choose-only``);
the entry's params carry them. A
candidate's runs are shared out to ``--workers`` processes (default 2).

0. With ``--leads`` (robust family): the validation family picks the tip lead
   (``MTJParams.tip_lead_s``) among those given at the start gains; then, with
   ``--friction-comps``, the friction compensation (``MTJParams.friction_compensation_n``)
   the same way; the search runs with them and the entry's params carry them. With
   ``--choose-only`` (and ``--start-installed``) the run ends there: ``--install`` then
   writes the installed entry back with the chosen parameters and the choice in its
   provenance (``chosen``), its gains and fuzzy tuner unchanged.
1. Fixed gains: a grid of one K_P, K_I and K_D for all axes (``GRID``, 27 candidates), then
   Nelder-Mead on the logarithms of six gains (x and y share theirs, the arm being symmetric
   about its axis to within its tendon pattern; K_D + ``tune_baselines.KD_OFFSET_S`` so that zero is
   reachable) from the best grid point with a simplex of a factor 2 per gain,
   ``--fixed-evals``. The grid spans K_D up to 0.15 s: on the dynamic twin the derivative
   term is mostly a feed-forward of the reference velocity (edot = v_ref - v), which a
   ripple needs, and a first search without the grid, started at K_D = 0, never left it.
2. Fuzzy-MTJ: Nelder-Mead on the logarithms of its range factors on the tuned fixed K_P and
   K_I, its K_D range and input scales (``tune_baselines.fuzzy_from``), ``--fuzzy-evals``.

Every evaluation is appended to ``--out``/compliance_ROBOT_PLANT.json as it finishes (a crash
loses nothing searched so far). eq. 15 and eq. 17 are run at the end as reports only.
``--install`` writes the result into ``tdcr_twin/control/compliance_baselines.json``, which
``control.baselines`` reads (``compliance_gains``, ``compliance_fuzzy``, ``make_controller``).
The fuzzy stage starts from scipy's default simplex (5 % of each log-coordinate): with 20
evaluations its ranges stay close to the starting factors 0.8-1.2 around the fixed gains.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

from training.threads import one_thread_by_default

if __name__ == "__main__":  # run as a script (not imported): before NumPy loads
    one_thread_by_default()

import numpy as np  # noqa: E402
from scipy.optimize import minimize  # noqa: E402

from tdcr_twin.tasks.benchmark import training_paths  # noqa: E402
from tdcr_twin.control import FixedGains, Gains, build_controller  # noqa: E402
from tdcr_twin.control.baselines import (COMPLIANCE_FILE, compliance_gains, compliance_params,  # noqa: E402
                                         make_controller)
from tdcr_twin.tasks.evaluation import track  # noqa: E402
from tdcr_twin.tasks.camera import CameraModel  # noqa: E402
from tdcr_twin.tasks.plants import PCCPlant, PlantVariant, TwinPlant  # noqa: E402
from tdcr_twin.robot import load  # noqa: E402
from tdcr_twin.tasks.trajectories import eq15, eq17  # noqa: E402
from tdcr_twin.sim.model import ModelOptions  # noqa: E402
from tdcr_twin.sim.twin import RandomizationRanges, Twin  # noqa: E402
from training.tune_baselines import fuzzy_from, to_gains, to_theta  # noqa: E402

FAILURE_COST_M = 0.2  # a run that did not track [m]: well above any tracking run's RMSE
GAIN_MARGIN = 1.5
MARGIN_PATHS = 2
GRID = {"kp": (0.25, 0.5, 1.0), "ki": (5.0, 10.0, 20.0), "kd": (0.0, 0.05, 0.15)}  # [-], [1/s], [s]


def robust_family(robot, n_twins: int, seed: int) -> list[PlantVariant]:
    """The robust family (``--family robust``) of the twin plant, drawn with ``seed``: the
    nominal twin with the ideal camera (first: the gain margin is taken on it), with a USB
    camera (30 fps, 60 +- 30 ms, 0.5 mm noise, 5 % dropped frames) and with a 150 ms one;
    ``n_twins`` twins of the training ranges (``Twin.randomize``) each with a camera 0-120 ms
    late; and the ranges' corners that are hardest to hold: damping 0.5x with 2 N of friction
    per tendon and a 100 ms camera, damping 2x with 2 N."""
    rng = np.random.default_rng([seed, 0xFA])
    usb = CameraModel(latency_s=0.06, jitter_s=0.03, fps=30.0, noise_m=0.0005, drop_rate=0.05)
    family = [PlantVariant("nominal"), PlantVariant("USB camera", camera=usb, seed=seed),
              PlantVariant("150 ms", camera=CameraModel(latency_s=0.15))]
    ranges = RandomizationRanges()
    for k in range(n_twins):
        drawn = ranges.draw(np.random.default_rng([seed, k]), robot.n_tendons)  # what Twin.randomize draws
        latency = float(rng.uniform(0.0, 0.12))
        family.append(PlantVariant(f"twin {k}", camera=CameraModel(latency_s=latency, jitter_s=0.01, fps=30.0,
                                                                    noise_m=0.0005), twin_parameters=drawn,
                                   seed=seed + k))
    n = robot.n_tendons
    family += [PlantVariant("damping 0.5x, 2 N, 100 ms", camera=CameraModel(latency_s=0.1),
                            twin_parameters={"damping_scale": 0.5, "tendon_friction_n": np.full(n, 2.0)}),
               PlantVariant("damping 2x, 2 N", twin_parameters={"damping_scale": 2.0, "tendon_friction_n": np.full(n, 2.0)})]
    return family


class PlantSet:
    """The plants a candidate is scored on: fresh plant objects per run (a twin keeps its
    randomized parameters across resets). ``family`` "nominal": the nominal twin and
    ``n_twins`` randomized ones, ideal camera; "robust": ``robust_family``."""

    def __init__(self, robot, plant: str, n_twins: int, seed: int, family: str = "nominal", dt_s: float = 0.05):
        self.robot, self.plant, self.family, self.seed = robot, plant, family, seed
        options = ModelOptions().for_period(dt_s)  # the twins' timestep divides the control period
        self.twins, self.variants = [], []
        if family not in ("nominal", "robust"):
            raise ValueError(f"family must be 'nominal' or 'robust', got {family!r}")
        if plant == "twin" and family == "robust":
            self.variants = robust_family(robot, n_twins, seed)
            self.twins = [Twin(robot, options) for _ in self.variants]
        elif plant == "twin":
            self.twins = [Twin(robot, options)]
            for k in range(n_twins):
                tw = Twin(robot, options)
                tw.randomize(np.random.default_rng([seed, k]))
                self.twins.append(tw)
        elif plant != "pcc":
            raise ValueError(f"plant must be 'pcc' or 'twin', got {plant!r}")

    def __len__(self) -> int:
        return len(self.twins) if self.plant == "twin" else 1

    def make(self, i: int, dt_s: float):
        """A fresh plant object of the ``i``-th plant."""
        if self.plant == "pcc":
            return PCCPlant(self.robot, dt_s=dt_s)
        if self.variants:
            return self.variants[i].make(self.robot, "twin", dt_s=dt_s, twin=self.twins[i])
        return TwinPlant(self.twins[i], dt_s=dt_s)

    def plants(self, dt_s: float) -> list:
        return [self.make(i, dt_s) for i in range(len(self))]


def run_outcome(robot, params, tuner, plant, traj) -> tuple[float, bool]:
    """A run's cost [m] and whether its pre-roll settled. The cost: its RMSE, plus the tip's
    distance from the path's first point when its pre-roll timed out (a loop in a limit cycle
    about the hold: on twins with tendon friction and little damping, gains that track the path
    hunt around the start by several mm and the path's RMSE alone still rewarded them);
    ``FAILURE_COST_M`` for a diverged or saturated run (not settled either)."""
    try:
        m = track(build_controller(robot, params), tuner, plant, traj).metrics
    except (RuntimeError, ValueError, FloatingPointError):  # a plant failure the run did not catch
        return FAILURE_COST_M, False
    rmse = m["rmse_m"]["norm"]
    if {"diverged", "saturated"} & set(m["problems"]) or not np.isfinite(rmse):
        return FAILURE_COST_M, False
    settled = bool(m["preroll_converged"])
    if not settled and m["preroll_error_m"] is not None:
        rmse += m["preroll_error_m"]  # a hold that never settled: a limit cycle the path's RMSE may hide
    return float(min(rmse, FAILURE_COST_M)), settled


def run_cost(robot, params, tuner, plant, traj) -> float:
    """A run's cost [m] (``run_outcome``)."""
    return run_outcome(robot, params, tuner, plant, traj)[0]


WORST_WEIGHT = 0.5  # the robust family's cost: (1 - this) x the mean run cost + this x the worst

# Runs in worker processes (``share``): the workers are forked after the task is built, so they
# inherit its plant sets and paths (path references are closures, twins MuJoCo objects: neither
# pickles); a job names them by their key here and carries only its tuner and parameters.
_SHARED: dict = {}
_POOL = None


def share(task, workers: int) -> None:
    """Run the costs of ``task``'s training and validation sets in ``workers`` forked processes
    (1: in this one). Every run builds its plant afresh from the same description, so the
    costs are the same either way."""
    global _POOL
    if _POOL is not None:
        _POOL.terminate()
        _POOL = None
    _SHARED.clear()
    if workers <= 1:
        return
    import multiprocessing

    for plants, paths in ((task.plants, task.train), (task.val_plants, task.val)):
        _SHARED[(id(plants), id(paths))] = (task.robot, plants, paths)
    _POOL = multiprocessing.get_context("fork").Pool(workers)


def _shared_run(job) -> tuple[float, bool]:
    key, params, tuner, i, j = job
    robot, plants, paths = _SHARED[key]
    return run_outcome(robot, params, tuner, plants.make(i, params.dt_s), paths[j])


def _run_outcomes(robot, params, plants: PlantSet, paths, jobs) -> list[tuple[float, bool]]:
    """Run outcomes (``run_outcome``) of ``jobs`` [(tuner, plant index, path index)], in the
    workers where these plants and paths are shared, else here."""
    key = (id(plants), id(paths))
    if _POOL is not None and key in _SHARED:
        return _POOL.map(_shared_run, [(key, params, tuner, i, j) for tuner, i, j in jobs], chunksize=1)
    return [run_outcome(robot, params, tuner, plants.make(i, params.dt_s), paths[j]) for tuner, i, j in jobs]


def _run_costs(robot, params, plants: PlantSet, paths, jobs) -> list[float]:
    return [cost for cost, _ in _run_outcomes(robot, params, plants, paths, jobs)]


def _set_jobs(make_tuner, plants: PlantSet, paths) -> list:
    return [(make_tuner(1.0), i, j) for j in range(len(paths)) for i in range(len(plants))]


def _margin_jobs(make_tuner, paths) -> list:
    return [(make_tuner(GAIN_MARGIN), 0, j) for j in range(min(MARGIN_PATHS, len(paths)))]


def set_value(plants: PlantSet, costs) -> float:
    """The cost of a set of run costs: their mean; for the robust family with the worst run's (``WORST_WEIGHT``)."""
    if plants.family == "robust":
        return float((1 - WORST_WEIGHT) * np.mean(costs) + WORST_WEIGHT * np.max(costs))
    return float(np.mean(costs))


def set_cost(robot, params, make_tuner, plants: PlantSet, paths) -> float:
    """Mean run cost over ``paths`` x plants (the robust family: with the worst run's,
    ``WORST_WEIGHT``); ``make_tuner(scale)`` builds a fresh tuner."""
    return set_outcome(robot, params, make_tuner, plants, paths)[0]


def set_outcome(robot, params, make_tuner, plants: PlantSet, paths) -> tuple[float, int]:
    """``set_cost`` and how many of its runs' pre-rolls did not settle (the verdict's "not
    tracked")."""
    outcomes = _run_outcomes(robot, params, plants, paths, _set_jobs(make_tuner, plants, paths))
    return set_value(plants, [c for c, _ in outcomes]), sum(not ok for _, ok in outcomes)


def margin_cost(robot, params, make_tuner, plants: PlantSet, paths) -> float:
    """The mean run cost over the first ``MARGIN_PATHS`` paths on the first plant with every
    gain ``GAIN_MARGIN`` times larger (``make_tuner(GAIN_MARGIN)``)."""
    return float(np.mean(_run_costs(robot, params, plants, paths, _margin_jobs(make_tuner, paths))))


def candidate_cost(robot, params, make_tuner, plants: PlantSet, paths) -> float:
    """The cost the baselines are tuned on: the worse of ``set_cost`` and ``margin_cost`` (their
    runs in one batch, so that the workers share them out)."""
    jobs = _set_jobs(make_tuner, plants, paths)
    costs = _run_costs(robot, params, plants, paths, jobs + _margin_jobs(make_tuner, paths))
    return max(set_value(plants, costs[:len(jobs)]), float(np.mean(costs[len(jobs):])))


def fuzzy_params(tuner) -> dict:
    return {"ranges": {k: [tuner.low[k].tolist(), tuner.high[k].tolist()] for k in ("kp", "ki", "kd")},
            "e_scale_m": float(tuner.e_scale[0]), "edot_scale_m_s": float(tuner.edot_scale[0])}


class Search:
    """The evaluation log, written to ``path`` after every evaluation, with progress on stderr."""

    def __init__(self, path: Path, header: dict):
        self.path, self.header, self.log, self.t0 = path, header, [], time.perf_counter()

    def record(self, stage: str, params: dict, cost_m: float) -> float:
        self.log.append({"stage": stage, **params, "cost_m": cost_m, "t_s": time.perf_counter() - self.t0})
        best = min(r["cost_m"] for r in self.log if r["stage"] == stage)
        print(f"{stage:<6} eval {len(self.log):3d}  cost {cost_m * 1e3:8.2f} mm  best {best * 1e3:8.2f} mm  "
              f"{time.perf_counter() - self.t0:6.0f} s", file=sys.stderr, flush=True)
        self.save()
        return cost_m

    def best(self, stage: str) -> dict:
        return min((r for r in self.log if r["stage"] == stage), key=lambda r: r["cost_m"])

    def save(self, **extra) -> None:
        self.header.update(extra)
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps({**self.header, "log": self.log}, indent=1))
        tmp.replace(self.path)


def entry_of(summary: dict) -> dict:
    """The baselines-file entry of a finished search's summary (its JSON file)."""
    if "fuzzy" not in summary or "fixed" not in summary:
        raise ValueError("the search is not finished (no fixed and fuzzy results in it)")
    fixed, fuzzy = summary["fixed"], summary["fuzzy"]

    def r4(v):  # four significant digits; what the log-coordinates give for a zero K_D is zero
        return 0.0 if abs(v) < 1e-9 else float(f"{v:.4g}")

    params = {k: r4(fixed[k]) for k in TUNED_PARAMS if fixed.get(k)}  # the law's parameters searched
    return {"fixed": [r4(v) for v in fixed["gains"]], **({"params": params} if params else {}),
            "fuzzy": {"ranges": {k: [[r4(v) for v in side] for side in r] for k, r in fuzzy["ranges"].items()},
                      "e_scale_m": r4(fuzzy["e_scale_m"]), "edot_scale_m_s": r4(fuzzy["edot_scale_m_s"])},
            "provenance": {"command": summary["command"], "training_paths": summary["training_paths"],
                           "validation_paths": summary["validation_paths"], "twins": summary["twins"],
                           "family": summary.get("family", "nominal"),
                           "validation_fixed_m": fixed["validation_m"], "validation_fuzzy_m": fuzzy["validation_m"],
                           "report_only": summary.get("report_only", {})}}


def install(robot_name: str, plant: str, entry: dict, file: Path | None = None) -> Path:
    """Write ``entry`` as ``robot_name``'s on ``plant`` into the baselines file ``file`` (default
    ``COMPLIANCE_FILE``), the rest kept."""
    file = COMPLIANCE_FILE if file is None else file
    table = json.loads(file.read_text()) if file.exists() else {}
    table.setdefault(robot_name, {})[plant] = entry
    file.write_text(json.dumps(table, indent=1, sort_keys=True) + "\n")
    return file


@dataclass(frozen=True)
class Task:
    """What a search scores on: the robot, the compliance law's parameters, the training paths
    on their plants, and the validation paths on theirs (never searched on)."""

    robot: object
    params: object
    plants: PlantSet
    train: list
    val_plants: PlantSet
    val: list


def drawn_task(robot, params, args) -> Task:
    """The task of a search's command line (``--plant``, ``--twins``, ``--seed``, ``--family``,
    ``--paths``, ``--val-paths``): training paths and plants of the seed, validation ones of the
    seed + 1, at ``params``' control period."""
    print(f"drawing {args.paths} training and {args.val_paths} validation paths ...", file=sys.stderr, flush=True)
    return Task(robot, params,
                PlantSet(robot, args.plant, args.twins, args.seed, args.family, dt_s=params.dt_s),
                training_paths(robot, np.random.default_rng(args.seed), args.paths),
                PlantSet(robot, args.plant, args.twins, args.seed + 1, args.family, dt_s=params.dt_s),
                training_paths(robot, np.random.default_rng(args.seed + 1), args.val_paths))


def task_header(task: Task, args, command: str) -> dict:
    """What a search's record says of its task (``drawn_task``) and command."""
    return {"command": command, "robot": task.robot.name, "plant": args.plant,
            "training_paths": [p.name for p in task.train], "validation_paths": [p.name for p in task.val],
            "twins": len(task.plants.twins) if args.plant == "twin" else 0, "seed": args.seed, "family": args.family,
            "plants": [v.name for v in task.plants.variants]}


def _choices(ap, args, name: str, lo: float, hi: float, what: str):
    """Stage 0's values of ``--NAME`` (comma-separated, in [lo, hi]), checked against what the
    stage needs (the robust family on the twin, start gains); None if not given."""
    text, flag = getattr(args, name), "--" + name.replace("_", "-")
    if text is None:
        return None
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if not values or not all(np.isfinite(v) and lo <= v <= hi + 1e-12 for v in values):
        ap.error(f"{flag} needs {what.format(hi=hi)}, comma-separated; got {text!r}")
    if args.family != "robust" or args.plant != "twin":
        ap.error(f"{flag} applies to --family robust on the twin plant")
    if args.start is None and not args.start_installed:
        ap.error(f"{flag} needs --start or --start-installed (chosen at the start gains)")
    return values


def parse_args(argv=None) -> argparse.Namespace:
    """The command line, checked; ``args.start``: None or the six gains of ``--start``;
    ``args.summary``, ``args.entry``: with ``--install-from``, the finished search it names and
    its baselines-file entry."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robot", default="default", help="preset name or robot TOML file")
    ap.add_argument("--plant", choices=("pcc", "twin"), help="the plant to tune for (needed unless --install-from)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the training paths and twins (validation: seed + 1)")
    ap.add_argument("--paths", type=int, default=6, help="training paths")
    ap.add_argument("--val-paths", type=int, default=6, help="validation paths")
    ap.add_argument("--twins", type=int, default=1, help="randomized twins besides the nominal one (twin plant)")
    ap.add_argument("--family", choices=("nominal", "robust"), default="nominal",
                    help="the twin plant's family: the nominal twin and --twins randomized ones with an ideal camera, "
                         "or robust_family (cameras 0-150 ms late, the training ranges' corners; mean and worst in "
                         "the cost; the tendon damping searched too)")
    ap.add_argument("--damping-start", type=float, default=100.0, metavar="N_S_M",
                    help="with --family robust: the tendon damping the search starts from [N s/m]")
    ap.add_argument("--filter-start", type=float, metavar="S",
                    help="with --family robust: also search the velocity filter's time constant (velocity_filter_s, "
                         "the tip's and the tendons' rates), from S [s]")
    ap.add_argument("--period", type=float, metavar="S",
                    help="the control period [s] (MTJParams.dt_s; default the law's 50 ms); the entry's params carry "
                         "it. The rig runs the MTJ every whole number of its inner periods (10 ms)")
    ap.add_argument("--preview", type=float, default=0.0, metavar="S",
                    help="the reference preview [s] (MTJParams.reference_preview_s; with --period: 50 ms less the "
                         "period keeps the 50 ms loop's aim)")
    ap.add_argument("--highpass", type=float, metavar="S",
                    help="the tendon damping's high-pass time constant [s] (MTJParams.tendon_damping_highpass_s; "
                         "default the law's); the entry's params carry it")
    ap.add_argument("--friction-comp", type=float, metavar="N",
                    help="the friction compensation [N] (MTJParams.friction_compensation_n; default off); the "
                         "entry's params carry it")
    ap.add_argument("--friction-adapt", type=float, metavar="G",
                    help="the friction adaptation's rate [N per m of error per s] "
                         "(MTJParams.friction_adaptation_n_m_s; default off; with --choose-only it is set on the "
                         "installed law before the choice); the entry's params carry it")
    ap.add_argument("--friction-comps", metavar="N,N,...",
                    help="robust family: friction compensations [N] (MTJParams.friction_compensation_n) the "
                         "validation family chooses among at the start gains, after --leads (needs --start or "
                         "--start-installed)")
    ap.add_argument("--choose-only", action="store_true",
                    help="with --start-installed: stage 0 only (--leads, --friction-comps) at the installed law; "
                         "--install writes the installed entry back with what was chosen")
    ap.add_argument("--leads", metavar="S,S,...",
                    help="robust family: tip leads [s] (MTJParams.tip_lead_s, at most the period) the validation "
                         "family chooses among at the start gains before the search (needs --start or "
                         "--start-installed); the search runs with the chosen one")
    ap.add_argument("--start-installed", action="store_true",
                    help="skip the grid and start Nelder-Mead at the installed baseline's gains")
    ap.add_argument("--start", metavar="KPxy,KPz,KIxy,KIz,KDxy,KDz",
                    help="skip the grid and start Nelder-Mead here")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                    help="processes the runs of a candidate are shared out to (default: 2, or 1 on one core)")
    ap.add_argument("--fixed-evals", type=int, default=45, help="Nelder-Mead evaluations after the grid")
    ap.add_argument("--fuzzy-evals", type=int, default=20)
    ap.add_argument("--out", default="training/results/compliance", help="output folder")
    ap.add_argument("--install", action="store_true", help="write the result into " + str(COMPLIANCE_FILE.name))
    ap.add_argument("--no-report", action="store_true", help="skip the report-only runs along eq. 15 and eq. 17")
    ap.add_argument("--install-from", metavar="JSON", help="no search: install the result of a finished one")
    args = ap.parse_args(argv)
    if args.install_from:  # the finished search's summary, checked here so that a refusal is argparse's
        args.summary = json.loads(Path(args.install_from).read_text())
        try:
            args.entry = entry_of(args.summary)
        except ValueError as exc:
            ap.error(f"{args.install_from}: {exc}")
        return args
    if args.plant is None:
        ap.error("--plant pcc|twin is needed")
    if args.start is not None:
        try:
            start = np.array([float(v) for v in args.start.split(",")])
        except ValueError:
            start = np.array([])
        if start.shape != (6,) or not np.all(np.isfinite(start)) or np.any(start < 0) or np.any(start[:4] <= 0):
            ap.error(f"--start needs six gains, K_P and K_I > 0, K_D >= 0; got {args.start!r}")
        args.start = start
    if args.period is not None and not (np.isfinite(args.period) and 0.001 <= args.period <= 0.2):
        ap.error(f"--period must be a control period in [0.001, 0.2] s, got {args.period!r}")
    if args.highpass is not None and not (np.isfinite(args.highpass) and 0 < args.highpass <= 10.0):
        ap.error(f"--highpass must be a time in (0, 10] s, got {args.highpass!r}")
    if args.friction_comp is not None and not (np.isfinite(args.friction_comp) and 0 <= args.friction_comp <= 10.0):
        ap.error(f"--friction-comp must be a tension in [0, 10] N, got {args.friction_comp!r}")
    if args.friction_adapt is not None and not (np.isfinite(args.friction_adapt) and 0 <= args.friction_adapt <= 1e4):
        ap.error(f"--friction-adapt must be a rate in [0, 10000] N/(m s), got {args.friction_adapt!r}")
    if not (np.isfinite(args.preview) and 0 <= args.preview <= 1.0):
        ap.error(f"--preview must be in [0, 1] s, got {args.preview!r}")
    period = 0.05 if args.period is None else args.period
    args.leads = _choices(ap, args, "leads", 0.0, period, "leads in [0, {hi:g}] s (at most the period)")
    args.friction_comps = _choices(ap, args, "friction_comps", 0.0, 10.0, "tensions in [0, {hi:g}] N")
    if args.choose_only and not (args.start_installed and (args.leads or args.friction_comps)):
        ap.error("--choose-only needs --start-installed and --leads or --friction-comps")
    for name in ("paths", "val_paths", "fixed_evals", "fuzzy_evals", "workers"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be >= 1")
    return args


def install_from(summary: dict, entry: dict) -> int:
    """``--install-from``: install a finished search's ``entry`` (``entry_of(summary)``; no search)."""
    print(f"installed {summary['robot']} on {summary['plant']} into {install(summary['robot'], summary['plant'], entry)}")
    return 0


TUNED_PARAMS = ("tendon_damping_n_s_m", "velocity_filter_s", "tip_lead_s", "dt_s", "reference_preview_s",
                "tendon_damping_highpass_s", "friction_compensation_n", "friction_adaptation_n_m_s")
# law_params', choose's, --period's, --preview's, --highpass's, --friction-comp's and --friction-adapt's
DAMPING_OFFSET_N_S_M = 10.0  # the tendon damping + this is searched in log-coordinates (zero reachable)


def law_params(theta) -> dict:
    """The law's parameters a ``theta`` beyond the six log-gains sets: the 7th coordinate is
    log(tendon_damping_n_s_m + ``DAMPING_OFFSET_N_S_M``), the 8th log(velocity_filter_s);
    {} for a 6-coordinate one."""
    out = {}
    if len(theta) > 6:
        out["tendon_damping_n_s_m"] = float(max(np.exp(theta[6]) - DAMPING_OFFSET_N_S_M, 0.0))
    if len(theta) > 7:
        out["velocity_filter_s"] = float(np.exp(theta[7]))
    return out


CHOICES = {"lead": ("tip_lead_s", "s"), "friction_compensation": ("friction_compensation_n", "n")}  # stage 0


def choose(search: Search, task: Task, start, what: str, values) -> float:
    """Stage 0 (``--leads``, ``--friction-comps``): the validation family picks ``what``
    (``CHOICES``: the MTJ parameter and its unit) among ``values`` at the start gains and
    task.params (the start's tendon damping, an earlier choice): the fewest runs whose
    pre-roll did not settle (what the verdict calls not tracked, and the targets count), then
    the lowest cost; the search then runs with it. The choice is saved under ``what``.
    Returns the chosen value."""
    field_name, unit = CHOICES[what]
    g = to_gains(to_theta(start))
    costs, unsettled = [], []
    for v in values:
        cost, n = set_outcome(task.robot, replace(task.params, **{field_name: v}), lambda k: FixedGains(g.scaled(k)),
                              task.val_plants, task.val)
        costs.append(cost)
        unsettled.append(n)
        print(f"{what} {v:.4f} {unit}: validation {cost * 1e3:.2f} mm, {n} pre-rolls not settled", file=sys.stderr,
              flush=True)
    best = float(values[min(range(len(values)), key=lambda k: (unsettled[k], costs[k]))])
    search.save(**{what: {f"choices_{unit}": list(values), "validation_m": costs, "unsettled": unsettled,
                          f"chosen_{unit}": best}})
    return best


def installed_entry(robot_name: str, plant: str) -> dict:
    """The robot's own installed entry on ``plant`` (ValueError if it has none: a choice at
    the installed gains needs them)."""
    table = json.loads(COMPLIANCE_FILE.read_text()) if COMPLIANCE_FILE.exists() else {}
    if plant not in table.get(robot_name, {}):
        raise ValueError(f"no compliance-law baseline installed for {robot_name!r} on the {plant} plant "
                         f"({COMPLIANCE_FILE}): search one first")
    return table[robot_name][plant]


def chosen_entry(installed: dict, summary: dict, set_params: dict | None = None) -> dict:
    """``--choose-only``: the installed entry with stage 0's choices in its params and, in its
    provenance, what chose them (``chosen``: the command, each choice's validation costs, the
    ``set_params`` under "set" and the entry's earlier choice under "before");
    ``set_params`` (``--friction-adapt``) are set in its params first (a zero removes one)."""
    made = {what: summary[what] for what in CHOICES if what in summary}
    values = {**(set_params or {}),
              **{CHOICES[what][0]: choice[f"chosen_{CHOICES[what][1]}"] for what, choice in made.items()}}
    params = {k: v for k, v in installed.get("params", {}).items() if k not in values}
    params.update({k: v for k, v in values.items() if v})  # a zero leaves the parameter out
    if not made:
        raise ValueError("--choose-only needs --leads or --friction-comps (nothing was chosen)")
    entry = {**installed, "params": params}
    chosen = {"command": summary["command"], "validation_paths": summary["validation_paths"], **made}
    if set_params:
        chosen["set"] = dict(set_params)
    before = installed.get("provenance", {}).get("chosen")
    if before:  # the earlier choice stays on record
        chosen["before"] = before
    entry["provenance"] = {**installed.get("provenance", {}), "chosen": chosen}
    return entry


def tune_fixed(search: Search, task: Task, start, evals: int, damping_start: float | None = None,
               filter_start: float | None = None):
    """Stage 1: the grid (unless ``start``), Nelder-Mead from its best, then the validation
    paths pick among the start, the search's best and its runner-up. With ``damping_start``
    [N s/m] the tendon damping is a seventh coordinate, with ``filter_start`` [s] (and
    ``damping_start``) the velocity filter's time constant an eighth. Returns the gains, the
    MTJ parameters (with what was found) and their validation cost [m]."""
    robot = task.robot

    def f_fixed(theta):
        g, tuned = to_gains(theta[:6]), law_params(theta)
        return search.record("fixed", {"gains": g.as_vector().tolist(), **tuned},
                             candidate_cost(robot, replace(task.params, **tuned), lambda k: FixedGains(g.scaled(k)),
                                            task.plants, task.train))

    if start is None:
        for kp in GRID["kp"]:
            for ki in GRID["ki"]:
                for kd in GRID["kd"]:
                    f_fixed(to_theta([kp, kp, ki, ki, kd, kd]))
        best = np.array(search.best("fixed")["gains"])
        start = best[[0, 2, 3, 5, 6, 8]]
    theta0 = to_theta(start)
    if damping_start is not None:
        theta0 = np.append(theta0, np.log(damping_start + DAMPING_OFFSET_N_S_M))
        if filter_start is not None:
            theta0 = np.append(theta0, np.log(filter_start))
    n = len(theta0)
    simplex = np.vstack([theta0] + [theta0 + np.log(2.0) * np.eye(n)[i] for i in range(n)])
    minimize(f_fixed, theta0, method="Nelder-Mead",
             options={"maxfev": evals, "initial_simplex": simplex, "xatol": 0.02, "fatol": 1e-6})
    ranked = sorted((r for r in search.log if r["stage"] == "fixed"), key=lambda r: r["cost_m"])
    keys = list(law_params(theta0))
    candidates = [(r["gains"], {k: r[k] for k in keys}) for r in ranked[:2]] + \
                 [(to_gains(theta0[:6]).as_vector().tolist(), law_params(theta0))]
    val_costs = [set_cost(robot, replace(task.params, **tuned),
                          lambda k, g=Gains.from_vector(g): FixedGains(g.scaled(k)), task.val_plants, task.val)
                 for g, tuned in candidates]
    best = int(np.argmin(val_costs))
    fixed, tuned = Gains.from_vector(candidates[best][0]), candidates[best][1]
    search.save(fixed={"gains": fixed.as_vector().tolist(), **tuned, "validation_m": min(val_costs),
                       "validation_candidates": [{"gains": g, **t, "validation_m": v}
                                                 for (g, t), v in zip(candidates, val_costs)]})
    print(f"fixed: {np.round(fixed.as_vector(), 4).tolist()}, {tuned}  validation "
          f"{min(val_costs) * 1e3:.2f} mm", file=sys.stderr)
    return fixed, replace(task.params, **tuned), min(val_costs)


def tune_fuzzy(search: Search, task: Task, fixed: Gains, evals: int) -> tuple[np.ndarray, float]:
    """Stage 2: Nelder-Mead on the Fuzzy-MTJ's log-coordinates around the tuned fixed gains
    (``tune_baselines.fuzzy_from``). Returns them and their validation cost [m]."""
    robot, params, gf = task.robot, task.params, fixed.as_vector()
    kd_hi = float(max(np.max(gf[6:9]), 0.005))

    def f_fuzzy(theta):
        return search.record("fuzzy", fuzzy_params(fuzzy_from(theta, gf)),
                             candidate_cost(robot, params, lambda k: fuzzy_from(theta, gf, k), task.plants, task.train))

    fz0 = np.log([0.8, 1.2, 0.8, 1.2, 0.01, kd_hi + 0.01, 0.005, 0.05])
    theta = minimize(f_fuzzy, fz0, method="Nelder-Mead",
                     options={"maxfev": evals, "xatol": 0.02, "fatol": 1e-6}).x
    return theta, set_cost(robot, params, lambda k: fuzzy_from(theta, gf, k), task.val_plants, task.val)


def report_runs(task: Task, fixed: Gains, fuzzy_theta) -> dict:
    """The paper's paths, never searched on: each tuner's run cost on a fresh first plant (the
    PCC plant or the nominal twin) [m]."""
    report = {}
    for name, traj in (("eq15", eq15()), ("eq17", eq17())):
        costs = {}
        for key, tuner in (("fixed_m", FixedGains(fixed)), ("fuzzy_m", fuzzy_from(fuzzy_theta, fixed.as_vector()))):
            p = PlantSet(task.robot, task.plants.plant, 0, 0, dt_s=task.params.dt_s).plants(task.params.dt_s)[0]  # no randomized twin
            costs[key] = run_cost(task.robot, task.params, tuner, p, traj)
        report[name] = costs
    return report


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.install_from:
        return install_from(args.summary, args.entry)
    robot = load(args.robot)
    fixed_params = {} if args.period is None else {"dt_s": args.period}  # what the entry carries besides the search's
    if args.preview:
        fixed_params["reference_preview_s"] = args.preview
    if args.highpass is not None:
        fixed_params["tendon_damping_highpass_s"] = args.highpass
    if args.friction_comp:
        fixed_params["friction_compensation_n"] = args.friction_comp
    if args.friction_adapt:
        fixed_params["friction_adaptation_n_m_s"] = args.friction_adapt
    params = compliance_params(**fixed_params)
    if args.choose_only:  # the installed law: its period, damping, lead and the rest
        installed_entry(robot.name, args.plant)  # refused here if there is none
        params = make_controller("fixed", robot.name, args.plant, law="compliance")[1]
        if args.friction_adapt is not None:
            params = replace(params, friction_adaptation_n_m_s=args.friction_adapt)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    command = "python training/tune_compliance.py " + " ".join(argv if argv is not None else sys.argv[1:])
    task = drawn_task(robot, params, args)
    share(task, args.workers)
    name = "choice" if args.choose_only else "compliance"  # a choice does not overwrite its search's record
    search = Search(out / f"{name}_{robot.name}_{args.plant}.json",
                    {**task_header(task, args, command), "law": "compliance", "dt_s": params.dt_s})

    start = args.start
    if start is None and args.start_installed:
        start = compliance_gains(robot.name, args.plant).as_vector()[[0, 2, 3, 5, 6, 8]]
    robust = args.family == "robust" and args.plant == "twin"
    lead, comp = 0.0, 0.0
    if (args.leads or args.friction_comps) and robust:
        if args.damping_start is not None and not args.choose_only:
            task = replace(task, params=replace(task.params, tendon_damping_n_s_m=args.damping_start))
        if args.leads:
            lead = choose(search, task, start, "lead", args.leads)
            task = replace(task, params=replace(task.params, tip_lead_s=lead))
        if args.friction_comps:
            comp = choose(search, task, start, "friction_compensation", args.friction_comps)
            task = replace(task, params=replace(task.params, friction_compensation_n=comp))
    if args.choose_only:
        share(task, 1)
        entry = chosen_entry(installed_entry(robot.name, args.plant), search.header,
                             {} if args.friction_adapt is None else {"friction_adaptation_n_m_s": args.friction_adapt})
        print(f"chosen: {entry['params']}", file=sys.stderr)
        if args.install:
            print(f"installed into {install(robot.name, args.plant, entry)}")
        return 0
    fixed, params, fixed_val = tune_fixed(search, task, start, args.fixed_evals,
                                          damping_start=args.damping_start if robust else None,
                                          filter_start=args.filter_start if robust else None)
    task = replace(task, params=params)
    if lead or comp or fixed_params:  # what stage 0 chose goes into the entry's params with the rest
        search.save(fixed={**search.header["fixed"], **fixed_params, **({"tip_lead_s": lead} if lead else {}),
                           **({"friction_compensation_n": comp} if comp else {})})
    fuzzy_theta, fuzzy_val = tune_fuzzy(search, task, fixed, args.fuzzy_evals)
    report = {} if args.no_report else report_runs(task, fixed, fuzzy_theta)
    fuzzy = fuzzy_params(fuzzy_from(fuzzy_theta, fixed.as_vector()))
    share(task, 1)  # the workers end
    search.save(fuzzy={**fuzzy, "validation_m": fuzzy_val}, report_only=report, wall_s=time.perf_counter() - search.t0)
    print(f"fixed gains {np.round(fixed.as_vector(), 4).tolist()}: validation {fixed_val * 1e3:.2f} mm\n"
          f"fuzzy {fuzzy}: validation {fuzzy_val * 1e3:.2f} mm\n"
          f"report only (not searched on): " + ", ".join(f"{k} fixed {v['fixed_m'] * 1e3:.2f} mm fuzzy "
                                                         f"{v['fuzzy_m'] * 1e3:.2f} mm" for k, v in report.items())
          + f"\n{len(search.log)} evaluations in {time.perf_counter() - search.t0:.0f} s; wrote {search.path}")
    if args.install:
        print(f"installed into {install(robot.name, args.plant, entry_of({**search.header, 'log': []}))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
