"""Evaluation of the DDPG training's actors: the actor exported for ``DRLGainTuner``
(``export_actor``, the NumPy path that the demo and the hardware run), and its deterministic
tracking as a run's ``eval`` group asks (``evaluate_run``): a path (``evaluate_path``) or the
validation paths of the training path generator (``evaluate_validation``); and the paper paths
a run of an arm is reported on (``report_paths``: the arm's own).

The evaluations take ``note``, a callable given one line per run (what was run, its result
[mm] and its wall time [s]): ``train_ddpg.py``'s final evaluation prints them.

torch, NumPy and the twin are imported when they are used, not with this module.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from training.config import VALIDATION

# The paper path each preset arm is measured on (as bench/studies/transfer.py's PATHS): eq. 15
# (the paper's simulation path) lies in the default arm's workspace, the eq. 17 circle (its
# hardware path, 0.503 m from the base) in the long arm's only; the long arm's transpose-
# Jacobian control does not reach the S-curl eq. 15 needs of it (tdcr_twin.robot._long).
ARM_PATHS = {"default": ("eq15",), "long": ("eq17",)}
PAPER_PATHS = ("eq15", "eq17")

Note = Callable[[str], None]


def noted(note: Note | None, label: str, value_m: float, t0: float) -> None:
    """With ``note``, one line ``"LABEL: X.XX mm (S.S s)"``: a run's cost or RMSE ``value_m`` [m]
    and the wall time since ``t0`` (``time.perf_counter()``) [s]."""
    if note is not None:
        note(f"{label}: {value_m * 1e3:.2f} mm ({time.perf_counter() - t0:.1f} s)")


def timed(note: Note | None, label: str, run: Callable[[], float]) -> float:
    """``run()``, a cost or RMSE [m], noted (``noted``)."""
    t0 = time.perf_counter()
    value = run()
    noted(note, label, value, t0)
    return value


def export_actor(actor, env_config: dict, path: Path, provenance: dict) -> Path:
    """The actor's linear layers and the environment's mappings, for DRLGainTuner."""
    import torch

    from tdcr_twin.control.drl import save_actor

    layers = [m for m in actor.modules() if isinstance(m, torch.nn.Linear)]
    weights = [(m.weight.detach().cpu().numpy(), m.bias.detach().cpu().numpy()) for m in layers]
    return save_actor(path, weights, {**env_config, **provenance})


def actor_plant(tuner, robot):
    """The nominal plant of an exported actor: the PCC plant for one trained on it, else the twin."""
    from tdcr_twin.control.baselines import actor_params
    from tdcr_twin.tasks.plants import PCCPlant, TwinPlant

    dt = actor_params(tuner).dt_s
    return PCCPlant(robot, dt_s=dt) if tuner.config.get("plant") == "pcc" else TwinPlant(robot, dt_s=dt)


def evaluate_path(actor_file: Path, robot_name: str, duration_s=None, trajectory: str = "eq15") -> dict:
    """Deterministic tracking of ``trajectory`` (eq15, eq17 or a CSV file of t,x,y,z) with the
    exported actor (the NumPy path that the demo and the hardware run), on the nominal twin, or
    on the PCC plant for an actor trained there."""
    from tdcr_twin.control import MTJController
    from tdcr_twin.control.baselines import actor_params
    from tdcr_twin.control.drl import DRLGainTuner
    from tdcr_twin.tasks.evaluation import track
    from tdcr_twin.robot import load
    from tdcr_twin.tasks.trajectories import load as load_trajectory

    robot = load(robot_name)
    traj = load_trajectory(trajectory)
    tuner = DRLGainTuner.load(actor_file)
    res = track(MTJController(robot, actor_params(tuner)), tuner, actor_plant(tuner, robot), traj, duration_s=duration_s)
    return res.metrics


_VALIDATION_PLANTS: dict = {}


def evaluate_validation(actor_file: Path, robot_name: str, n_paths: int, seed: int, margin: bool = False,
                        note: Note | None = None, family: str = "nominal") -> dict:
    """The exported actor's mean RMSE over the validation paths of the training path generator
    (``gain_tuning.training_pool`` with ``seed``: ``benchmark.training_paths`` redrawn up to 30
    times, so that more than six can be drawn; the environment trains on ``seed - 1``'s) on
    its plant: the PCC plant, or the nominal twin and one randomized twin of ``seed``
    (``tune_compliance.PlantSet``; ``family="robust"``: the robust family of ``seed`` with
    three twins, ``tune_compliance.robust_family``, late cameras and the ranges' corners, whose
    cost is, as the searches', half the mean and half the worst run), a failed run costing ``tune_compliance.FAILURE_COST_M``:
    the compliance baselines' validation cost, so the two compare. ``margin``: ``mean_m`` is
    the baselines' margin cost instead (``tune_compliance.candidate_cost``: the worse of that
    and the first two paths with every gain x1.5), ``nominal_m`` the mean RMSE. ``note``: a
    line when the paths are drawn, then one per run (``timed``)."""
    from tdcr_twin.control import ScaledGains
    from tdcr_twin.control.baselines import actor_params
    from tdcr_twin.control.drl import DRLGainTuner
    from tdcr_twin.envs.gain_tuning import training_pool
    from tdcr_twin.robot import load
    from training.tune_compliance import GAIN_MARGIN, MARGIN_PATHS, PlantSet, set_value, margin_cost, run_cost

    robot = load(robot_name)
    tuner = DRLGainTuner.load(actor_file)
    plant = "pcc" if tuner.config.get("plant") == "pcc" else "twin"
    t0 = time.perf_counter()
    paths = training_pool(robot, n_paths, seed)  # made once per process, like the environment's
    if note is not None:  # drawing them takes seconds a path, the first time
        note(f"{n_paths} validation path{'s' * (n_paths != 1)} of seed {seed} ready ({time.perf_counter() - t0:.1f} s)")
    params = actor_params(tuner)
    key = (robot_name, n_paths, seed, plant, family, params.dt_s)
    if key not in _VALIDATION_PLANTS:  # the twins made once per run, not at every evaluation
        _VALIDATION_PLANTS[key] = PlantSet(robot, plant, 3 if family == "robust" else 1, seed, family, dt_s=params.dt_s)
    plants = _VALIDATION_PLANTS[key]
    if plants.variants:
        names = [v.name for v in plants.variants]
    else:
        names = ["PCC plant"] if plant == "pcc" else ["nominal twin"] + [
            f"randomized twin {k}" for k in range(1, len(plants.twins))]
    costs = [timed(note, f"validation path {i}/{len(paths)}, {name}", lambda: run_cost(robot, params, tuner, p, traj))
             for i, traj in enumerate(paths, 1) for name, p in zip(names, plants.plants(params.dt_s))]
    nominal = sum(costs) / len(costs)
    # the cost the searches select on: the mean, or for the robust family the mean and the worst run
    out = {"mean_m": set_value(plants, costs), "max_m": max(costs), "runs": len(costs), "nominal_m": nominal}
    if margin:  # tune_compliance.candidate_cost, from the nominal runs above and the x1.5 ones
        # margin_cost path by path (one run each: its first plant), so that each is noted; their
        # mean is margin_cost over the paths
        k = min(MARGIN_PATHS, len(paths))
        margins = [timed(note, f"margin run {i}/{k} (gains x{GAIN_MARGIN:g}), {names[0]}",
                         lambda: margin_cost(robot, params, lambda s: ScaledGains(tuner, s), plants, [traj]))
                   for i, traj in enumerate(paths[:k], 1)]
        out["margin_m"] = sum(margins) / len(margins)
        out["mean_m"] = max(out["nominal_m"], out["margin_m"])
    return out


def evaluate_run(actor_file: Path, cfg: dict, note: Note | None = None) -> dict:
    """The evaluation of a run's config (``cfg["eval"]``, ``cfg["env"]``) of the exported actor:
    ``eval.trajectory`` (``evaluate_path`` over ``eval.duration_s``) or, for ``"validation"``,
    the validation paths (``evaluate_validation``: ``eval.paths`` of seed ``env.paths_seed + 1``,
    the margin cost with ``eval.margin``). Returns ``{"rmse_mm": {"norm", "x", "y", "z"},
    "max_mm"}`` (no per-axis values, NaN, for the validation paths, which add ``"nominal_mm"``:
    their mean RMSE whatever the cost). ``note``: a line per run (``timed``)."""
    e, env = cfg["eval"], cfg["env"]
    if e["trajectory"] == VALIDATION:
        v = evaluate_validation(actor_file, env["robot"], e["paths"], int(env.get("paths_seed", 0)) + 1,
                                margin=e.get("margin", False), note=note, family=e.get("family", "nominal"))
        return {"rmse_mm": {"norm": v["mean_m"] * 1e3, "x": float("nan"), "y": float("nan"), "z": float("nan")},
                "max_mm": v["max_m"] * 1e3, "nominal_mm": v["nominal_m"] * 1e3}
    t0 = time.perf_counter()
    m = evaluate_path(actor_file, env["robot"], e["duration_s"], e["trajectory"])
    noted(note, str(e["trajectory"]), m["rmse_m"]["norm"], t0)
    return {"rmse_mm": {k: v * 1e3 for k, v in m["rmse_m"].items()}, "max_mm": m["max_error_m"] * 1e3}


def report_paths(robot_name: str) -> tuple[str, ...]:
    """The paper paths a run of ``robot_name`` is reported on: the arm's own (``ARM_PATHS``: eq15
    for ``default``, eq17 for ``long``); for another robot, those of eq15 and eq17 in its
    workspace (``trajectories.check_reachable`` with its working tension limit, as ``tdcr-twin
    track`` checks a path; about 0.5 s each), possibly none."""
    if robot_name in ARM_PATHS:
        return ARM_PATHS[robot_name]
    from tdcr_twin.pcc.statics import PCCStatics
    from tdcr_twin.robot import load
    from tdcr_twin.tasks.trajectories import UnreachablePathError, check_reachable, load as load_trajectory

    robot = load(robot_name)
    reached = []
    for name in PAPER_PATHS:
        try:
            check_reachable(load_trajectory(name), PCCStatics(robot), max_tension_n=robot.tendons.working_limit_n,
                            samples=12)
        except UnreachablePathError:
            continue
        reached.append(name)
    return tuple(reached)


def report_runs(actor_file: Path, robot_name: str, paths=None, note: Note | None = None) -> dict:
    """``{path: RMSE [mm]}`` of the exported actor on each of ``paths`` (default:
    ``report_paths(robot_name)``), over the whole path (``evaluate_path``; reports only, never
    selected on). ``note``: a line per path (``timed``)."""
    return {name: round(timed(note, f"{name} (report only)",
                              lambda: evaluate_path(actor_file, robot_name, None, name)["rmse_m"]["norm"]) * 1e3, 3)
            for name in (report_paths(robot_name) if paths is None else paths)}
