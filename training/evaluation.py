"""Evaluation of the DDPG training's actors: the actor exported for ``DRLGainTuner``
(``export_actor``, the NumPy path that the demo and the hardware run), and its deterministic
tracking as a run's ``eval`` group asks (``evaluate_run``): a path (``evaluate_path``) or the
validation paths of the training path generator (``evaluate_validation``).

torch, NumPy and the twin are imported when they are used, not with this module.
"""

from __future__ import annotations

from pathlib import Path

from training.config import VALIDATION

def export_actor(actor, env_config: dict, path: Path, provenance: dict) -> Path:
    """The actor's linear layers and the environment's mappings, for DRLGainTuner."""
    import torch

    from tdcr_twin.control.drl import save_actor

    layers = [m for m in actor.modules() if isinstance(m, torch.nn.Linear)]
    weights = [(m.weight.detach().cpu().numpy(), m.bias.detach().cpu().numpy()) for m in layers]
    return save_actor(path, weights, {**env_config, **provenance})


def actor_params(tuner):
    """The MTJ parameters an exported actor's gains are for: its config's law as the baselines
    run it."""
    from tdcr_twin.control.baselines import baseline_params, compliance_params

    return compliance_params() if tuner.law == "compliance" else baseline_params()


def actor_plant(tuner, robot):
    """The nominal plant of an exported actor: the PCC plant for one trained on it, else the twin."""
    from tdcr_twin.tasks.plants import PCCPlant, TwinPlant

    dt = actor_params(tuner).dt_s
    return PCCPlant(robot, dt_s=dt) if tuner.config.get("plant") == "pcc" else TwinPlant(robot, dt_s=dt)


def evaluate_path(actor_file: Path, robot_name: str, duration_s=None, trajectory: str = "eq15") -> dict:
    """Deterministic tracking of ``trajectory`` (eq15, eq17 or a CSV file of t,x,y,z) with the
    exported actor (the NumPy path that the demo and the hardware run), on the nominal twin, or
    on the PCC plant for an actor trained there."""
    from tdcr_twin.control import MTJController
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


def evaluate_validation(actor_file: Path, robot_name: str, n_paths: int, seed: int, margin: bool = False) -> dict:
    """The exported actor's mean RMSE over the validation paths of the training path generator
    (``gain_tuning.training_pool`` with ``seed``: ``benchmark.training_paths`` redrawn up to 30
    times, so that more than six can be drawn; the environment trains on ``seed - 1``'s) on
    its plant: the PCC plant, or the nominal twin and one randomized twin of ``seed``
    (``tune_compliance.PlantSet``), a failed run costing ``tune_compliance.FAILURE_COST_M``:
    the compliance baselines' validation cost, so the two compare. ``margin``: ``mean_m`` is
    the baselines' margin cost instead (``tune_compliance.candidate_cost``: the worse of that
    and the first two paths with every gain x1.5), ``nominal_m`` the mean RMSE."""
    from tdcr_twin.control import ScaledGains
    from tdcr_twin.control.drl import DRLGainTuner
    from tdcr_twin.envs.gain_tuning import training_pool
    from tdcr_twin.robot import load
    from training.tune_compliance import PlantSet, margin_cost, run_cost

    robot = load(robot_name)
    tuner = DRLGainTuner.load(actor_file)
    plant = "pcc" if tuner.config.get("plant") == "pcc" else "twin"
    paths = training_pool(robot, n_paths, seed)  # made once per process, like the environment's
    key = (robot_name, n_paths, seed, plant)
    if key not in _VALIDATION_PLANTS:  # the twins made once per run, not at every evaluation
        _VALIDATION_PLANTS[key] = PlantSet(robot, plant, 1, seed)
    plants = _VALIDATION_PLANTS[key]
    params = actor_params(tuner)
    costs = [run_cost(robot, params, tuner, p, traj) for traj in paths for p in plants.plants(params.dt_s)]
    nominal = sum(costs) / len(costs)
    out = {"mean_m": nominal, "max_m": max(costs), "runs": len(costs), "nominal_m": nominal}
    if margin:  # tune_compliance.candidate_cost, from the nominal runs above and the x1.5 ones
        out["margin_m"] = margin_cost(robot, params, lambda k: ScaledGains(tuner, k), plants, paths)
        out["mean_m"] = max(out["nominal_m"], out["margin_m"])
    return out


def evaluate_run(actor_file: Path, cfg: dict) -> dict:
    """The evaluation of a run's config (``cfg["eval"]``, ``cfg["env"]``) of the exported actor:
    ``eval.trajectory`` (``evaluate_path`` over ``eval.duration_s``) or, for ``"validation"``,
    the validation paths (``evaluate_validation``: ``eval.paths`` of seed ``env.paths_seed + 1``,
    the margin cost with ``eval.margin``). Returns ``{"rmse_mm": {"norm", "x", "y", "z"},
    "max_mm"}`` (no per-axis values, NaN, for the validation paths, which add ``"nominal_mm"``:
    their mean RMSE whatever the cost)."""
    e, env = cfg["eval"], cfg["env"]
    if e["trajectory"] == VALIDATION:
        v = evaluate_validation(actor_file, env["robot"], e["paths"], int(env.get("paths_seed", 0)) + 1,
                                margin=e.get("margin", False))
        return {"rmse_mm": {"norm": v["mean_m"] * 1e3, "x": float("nan"), "y": float("nan"), "z": float("nan")},
                "max_mm": v["max_m"] * 1e3, "nominal_mm": v["nominal_m"] * 1e3}
    m = evaluate_path(actor_file, env["robot"], e["duration_s"], e["trajectory"])
    return {"rmse_mm": {k: v * 1e3 for k, v in m["rmse_m"].items()}, "max_mm": m["max_error_m"] * 1e3}
