"""The baselines, tuned: fixed-gain MTJ and Fuzzy-MTJ, for each of the two MTJ laws.

``make_controller(controller, robot, plant, law=None)`` is the one entry point: fixed and
fuzzy run the compliance law by default, with the baselines of ``compliance_baselines.json``
(per arm and plant, tuned by ``training/tune_compliance.py`` on the training path generator;
``compliance_gains``, ``compliance_fuzzy``); ``law="paper"`` gives the paper law's baselines
below (``BASELINES``, ``make_tuner``), and DRL-MTJ runs the law its actor file names (``shipped_policy``).
``"online-jacobian"`` is the model-less peer (``online_jacobian.OnlineJacobianController``), with
the gains and parameters of ``online_jacobian_baselines.json`` (per arm and plant, tuned by
``training/tune_online_jacobian.py`` on the same training paths and plants; ``online_jacobian_entry``).

The paper law's baselines: each was tuned by ``python training/tune_baselines.py --robot NAME`` (seed 0) on a training
path that is neither eq. 15 nor eq. 17: eight seeded minimum-jerk moves between random
one-plane bends (``trajectories.random_moves``), the worst of the PCC plant, the nominal twin
and the PCC plant with 1.5x the gains. The search records are ``training/results/``;
``docs/baselines.md`` describes them. The search chose the plain transpose Jacobian (h off):
with h the best grid cost was worse. Gains depend on the arm (its compliance sets the loop
gain): tune your own robot with ``training/tune_baselines.py --robot FILE.toml``.

Every table is looked up by the robot's name (``Robot.name``): a robot that ``tdcr-twin identify``
fitted from an arm is named ``ARM_identified`` and gets ``ARM``'s baselines and actors
(``baseline_arm``, with a note on stderr saying whose); any other robot without an entry gets
the default arm's, with a note.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from .fuzzy import FuzzyGainTuner
from .mtj import LAWS, Gains, MTJParams
from .online_jacobian import OnlineJacobianParams
from .tuners import FixedGains

__all__ = ["BASELINES", "COMPLIANCE_BASELINES", "COMPLIANCE_FILE", "CONTROLLERS", "DEFAULT_POLICY",
           "IDENTIFIED_SUFFIX", "LAWS", "MTJ_CONTROLLERS", "ONLINE_JACOBIAN_FILE", "baseline_arm", "baseline_params", "compliance_fuzzy", "compliance_gains",
           "actor_params", "compliance_params", "default_law", "law_overrides", "identified_from", "make_controller", "make_tuner", "online_jacobian_entry", "shipped_policy"]

# The paper law's baselines, per robot: fixed gains in eq. 14 order (K_P x, y, z; K_I x, y, z;
# K_D x, y, z), and the fuzzy tuner's per-axis [low, high] of each gain and its input scales;
# tuned by training/tune_baselines.py, written by training/write_baselines.py.
PAPER_FILE = Path(__file__).with_name("paper_baselines.json")
BASELINES = json.loads(PAPER_FILE.read_text())

MTJ_CONTROLLERS = ("fixed", "fuzzy", "drl")  # the MTJ laws' gain tuners
CONTROLLERS = MTJ_CONTROLLERS + ("online-jacobian",)  # and the model-less peer

# The compliance-normalized law's baselines (MTJParams(law="compliance"); gains in eq. 14
# order and that law's units: K_P [-], K_I [1/s], K_D [s]), per robot and plant: fixed gains
# and a Fuzzy-MTJ, tuned by training/tune_compliance.py on the training path generator
# (tdcr_twin.tasks.benchmark.training_paths), with the command and validation cost of each. An arm
# without an entry for the plant gets the default arm's for that plant, with a note (and
# PROVISIONAL_COMPLIANCE, the hold runs of docs/workspace_control.md, if that is missing too);
# a robot identified from an arm (ARM_identified, IDENTIFIED_SUFFIX below) gets that arm's.
COMPLIANCE_FILE = Path(__file__).with_name("compliance_baselines.json")
PROVISIONAL_COMPLIANCE = [0.2, 0.2, 0.2, 8.0, 8.0, 8.0, 0.0, 0.0, 0.0]


def _compliance_table() -> dict:
    if not COMPLIANCE_FILE.exists():
        return {}
    return json.loads(COMPLIANCE_FILE.read_text())


COMPLIANCE_BASELINES = _compliance_table()

# The shipped DRL-MTJ actors, one per built-in arm that has one (training/train_ddpg.py;
# provenance in each file's config and in tdcr_twin/policies/drl_mtj_NAME.md).
POLICIES = Path(__file__).resolve().parents[1] / "policies"
DEFAULT_POLICY = POLICIES / "drl_mtj_default.npz"


# ``tdcr-twin identify`` names the robot it fits ARM_identified (sim2real/identify.py): the
# same arm with a fitted Young's modulus, so ARM's tuned baselines and actors are the ones
# for it. A robot whose own name has no entry takes those of the arm it was identified from.
IDENTIFIED_SUFFIX = "_identified"


def identified_from(robot_name: str) -> str | None:
    """The robot ``robot_name`` was identified from (``"long"`` for ``"long_identified"``;
    one level: ``"long_identified"`` for ``"long_identified_identified"``), or None if the
    name is not an identified robot's."""
    base = robot_name[:-len(IDENTIFIED_SUFFIX)] if robot_name.endswith(IDENTIFIED_SUFFIX) else ""
    return base or None


def baseline_arm(robot_name: str, tuned) -> str | None:
    """The name under which ``robot_name``'s baselines are found among ``tuned`` (names of
    tuned arms): its own if tuned, else that of the arm it was identified from (through
    ``identified_from``, as many levels as it takes), else None."""
    name = robot_name
    while name is not None:
        if name in tuned:
            return name
        name = identified_from(name)
    return None


def _lookup(robot_name: str, table: dict, what: str):
    """``table``'s entry for ``robot_name`` (``baseline_arm``) or None; a note on stderr when
    the entry is that of the arm the robot was identified from."""
    arm = baseline_arm(robot_name, table)
    if arm is not None and arm != robot_name:
        print(f"note: robot {robot_name!r} was identified from {arm!r} (tdcr-twin identify): using the {arm!r} "
              f"arm's {what}", file=sys.stderr)
    return None if arm is None else table[arm]


def shipped_policy(robot_name: str, plant: str | None = None) -> Path:
    """The shipped actor of ``robot_name`` for ``plant`` (``drl_mtj_ROBOT_PLANT.npz``, trained
    on that plant), else the arm's (``drl_mtj_ROBOT.npz``), else, for a robot identified from
    an arm (``identified_from``), that arm's as above, else the default arm's."""
    name = robot_name
    while name is not None:
        for file in ([f"drl_mtj_{name}_{plant}.npz"] if plant else []) + [f"drl_mtj_{name}.npz"]:
            if (POLICIES / file).exists():
                return POLICIES / file
        name = identified_from(name)
    return DEFAULT_POLICY


def baseline_params(**overrides) -> MTJParams:
    """The MTJ parameters the baselines were tuned with (h off, 50 ms period)."""
    return MTJParams(**{"use_h": False, **overrides})


# The compliance baselines' reference governor and null-space leak (MTJParams.error_limit_m,
# null_leak_s) and its tip prediction over the camera frame's age (predict_tip: no change
# with an ideal camera); the choices are explained in control/mtj.py's docstring.
COMPLIANCE_LAW = {"error_limit_m": 0.03, "null_leak_s": 0.3, "predict_tip": True, "tip_offset_age_s": 0.1,
                  "tendon_damping_highpass_s": 0.1}


def compliance_params(**overrides) -> MTJParams:
    """MTJ parameters of the compliance-normalized law as its baselines run it (h off, 50 ms
    period, ``COMPLIANCE_LAW``)."""
    return MTJParams(**{"use_h": False, "law": "compliance", **COMPLIANCE_LAW, **overrides})


def law_overrides(params: MTJParams) -> dict:
    """The fields of ``params`` that differ from its law's parameters as the baselines run it
    (``compliance_params()`` or ``baseline_params()``), JSON-able: what an actor file carries
    (config ``mtj_params``) so that it runs the loop it was trained in."""
    from dataclasses import fields

    ref = compliance_params() if params.law == "compliance" else baseline_params()
    out = {}
    for f in fields(MTJParams):
        v, r = getattr(params, f.name), getattr(ref, f.name)
        if not np.array_equal(np.asarray(v, dtype=object), np.asarray(r, dtype=object)):
            out[f.name] = np.asarray(v).tolist() if isinstance(v, np.ndarray) else v
    return out


def actor_params(tuner, **overrides) -> MTJParams:
    """The MTJ parameters an exported actor's gains are for: its config's law as the baselines
    run it, with the config's ``mtj_params`` (the loop it was trained in; actor files from
    before that key run the law's defaults) and then ``overrides``."""
    base = compliance_params if tuner.law == "compliance" else baseline_params
    return base(**{**tuner.config.get("mtj_params", {}), **overrides})


def _compliance_entry(robot_name: str, plant: str) -> dict | None:
    if plant not in ("pcc", "twin"):
        raise ValueError(f"plant must be 'pcc' or 'twin', got {plant!r}")
    tuned = {name: e[plant] for name, e in COMPLIANCE_BASELINES.items() if plant in e}
    entry = _lookup(robot_name, tuned, f"compliance-law baseline on the {plant} plant")
    if entry is None:
        print(f"note: no compliance-law baseline for robot {robot_name!r} on the {plant} plant; using the default "
              f"arm's (tune yours with training/tune_compliance.py --robot FILE.toml --plant {plant} --install)",
              file=sys.stderr)
        entry = COMPLIANCE_BASELINES.get("default", {}).get(plant)
    return entry


def compliance_tuned_params(robot_name: str, plant: str) -> dict:
    """The MTJ parameters tuned with the compliance law's gains for ``robot_name`` on ``plant``
    (the entry's "params": the tendon damping of a robust search), {} where none were."""
    entry = _compliance_entry(robot_name, plant)
    return dict(entry.get("params", {})) if entry is not None else {}


def compliance_gains(robot_name: str, plant: str) -> Gains:
    """The compliance law's fixed gains for ``robot_name`` on ``plant`` ("pcc" or "twin")."""
    entry = _compliance_entry(robot_name, plant)
    return Gains.from_vector(PROVISIONAL_COMPLIANCE if entry is None else entry["fixed"])


def compliance_fuzzy(robot_name: str, plant: str) -> FuzzyGainTuner:
    """The compliance law's Fuzzy-MTJ for ``robot_name`` on ``plant``."""
    entry = _compliance_entry(robot_name, plant)
    if entry is None or "fuzzy" not in entry:
        raise ValueError(f"no tuned compliance-law Fuzzy-MTJ for {robot_name!r} on {plant!r} "
                         "(training/tune_compliance.py --install)")
    return _fuzzy_tuner(entry["fuzzy"])


def _fuzzy_tuner(f: dict) -> FuzzyGainTuner:
    """A Fuzzy-MTJ from a baselines entry: per-axis ranges of each gain and the input scales."""
    return FuzzyGainTuner(f["ranges"], e_scale_m=f["e_scale_m"], edot_scale_m_s=f["edot_scale_m_s"])


def _tuned(robot_name: str) -> dict:
    entry = _lookup(robot_name, BASELINES, "paper-law baselines")
    if entry is not None:
        return entry
    print(f"note: no tuned baseline for robot {robot_name!r}; using the default arm's "
          "(tune yours with training/tune_baselines.py --robot FILE.toml)", file=sys.stderr)
    return BASELINES["default"]


def make_tuner(name: str, robot_name: str = "default", *, gains: Gains | None = None, policy=None):
    """``"fixed"`` (the tuned gains of ``robot_name``, or ``gains``), ``"fuzzy"`` (its tuned
    Fuzzy-MTJ) or ``"drl"`` (the actor file ``policy``, default: the one shipped for the robot)."""
    if name not in MTJ_CONTROLLERS:
        raise ValueError(f"unknown MTJ controller {name!r}; available: {list(MTJ_CONTROLLERS)}")
    if policy is not None and name != "drl":
        raise ValueError(f"a policy file applies to the drl controller only, not to {name!r}")
    if name == "drl":
        from .drl import DRLGainTuner

        if gains is not None:
            raise ValueError("explicit gains apply to the fixed controller only, not to 'drl'")
        tuner = DRLGainTuner.load(shipped_policy(robot_name) if policy is None else policy)
        trained_on = tuner.config.get("robot")
        if trained_on != robot_name:
            print(f"note: the policy was trained on robot {trained_on!r}, running it on {robot_name!r}",
                  file=sys.stderr)
        return tuner
    if name == "fixed":
        return FixedGains(gains if gains is not None else Gains.from_vector(_tuned(robot_name)["fixed"]))
    if gains is not None:
        raise ValueError(f"explicit gains apply to the fixed controller only, not to {name!r}")
    return _fuzzy_tuner(_tuned(robot_name)["fuzzy"])




# The online-Jacobian peer's gains and parameters, per robot and plant (training/tune_online_jacobian.py).
ONLINE_JACOBIAN_FILE = Path(__file__).with_name("online_jacobian_baselines.json")


def online_jacobian_entry(robot_name: str, plant: str) -> dict:
    """The online-Jacobian controller's entry for ``robot_name`` on ``plant``: {"gains": 9 in
    eq. 14's order, "params": OnlineJacobianParams fields, "provenance": ...}; the default
    arm's, with a note, for a robot without one (``baseline_arm`` for identified robots)."""
    if plant not in ("pcc", "twin"):
        raise ValueError(f"plant must be 'pcc' or 'twin', got {plant!r}")
    table = json.loads(ONLINE_JACOBIAN_FILE.read_text()) if ONLINE_JACOBIAN_FILE.exists() else {}
    tuned = {name: e[plant] for name, e in table.items() if plant in e}
    entry = _lookup(robot_name, tuned, f"online-Jacobian controller on the {plant} plant")
    if entry is None:
        if "default" not in tuned:
            raise ValueError(f"no online-Jacobian controller tuned for the {plant} plant ({ONLINE_JACOBIAN_FILE}): "
                             f"training/tune_online_jacobian.py --robot default --plant {plant} --install")
        print(f"note: no online-Jacobian controller tuned for robot {robot_name!r} on the {plant} plant; using the "
              f"default arm's (tune yours with training/tune_online_jacobian.py --robot FILE.toml --plant {plant} "
              "--install)", file=sys.stderr)
        entry = tuned["default"]
    return entry


def default_law(controller: str) -> str:
    """The law a controller runs with unless told otherwise: the compliance law for the fixed
    and fuzzy baselines (tuned per plant on the training path generator); for the DRL actors
    the law in the actor's file ("paper" for the first ones: ``make_controller`` reads it, and
    the MTJParams it returns say it)."""
    if controller == "online-jacobian":
        return "online-jacobian"
    return "paper" if controller == "drl" else "compliance"


def make_controller(controller: str, robot_name: str, plant: str, *, law: str | None = None, gains: Gains | None = None,
                    policy=None, **param_overrides):
    """(gain tuner, MTJParams) of a named controller on ``plant`` ("pcc" or "twin"; a real
    robot runs the twin's). ``law`` None: ``default_law(controller)``. With ``law="paper"``
    the fixed and fuzzy controllers are the paper law's baselines (``BASELINES``, one per arm,
    kept for comparison and for the paper's tables); with ``law="compliance"`` they are that
    law's per-plant baselines. A DRL actor (``policy``, default ``shipped_policy(robot_name,
    plant)``) runs the law its file names and refuses another. ``param_overrides`` go to the MTJParams (dt_s, use_h, ...)."""
    if plant not in ("pcc", "twin"):
        raise ValueError(f"plant must be 'pcc' or 'twin', got {plant!r}")
    if law is not None and law not in LAWS:
        raise ValueError(f"law must be one of {list(LAWS)}, got {law!r}")
    if controller not in CONTROLLERS:
        raise ValueError(f"unknown controller {controller!r}; available: {list(CONTROLLERS)}")
    if controller == "online-jacobian":  # its own law: gains in the compliance law's units
        if law is not None:
            raise ValueError(f"the online-jacobian controller has its own law; --law {law} applies to the MTJ controllers")
        if policy is not None:
            raise ValueError("a policy file applies to the drl controller only, not to 'online-jacobian'")
        entry = online_jacobian_entry(robot_name, plant)
        tuner = FixedGains(gains if gains is not None else Gains.from_vector(entry["gains"]))
        return tuner, OnlineJacobianParams(**{**entry.get("params", {}), **param_overrides})
    if controller == "drl":  # the actor's file says which law its gains are for
        tuner = make_tuner("drl", robot_name, gains=gains, policy=shipped_policy(robot_name, plant) if policy is None
                           else policy)
        if law is not None and law != tuner.law:
            raise ValueError(f"the DRL actor sets the {tuner.law} law's gains; it cannot run the {law} law")
        return tuner, actor_params(tuner, **param_overrides)
    law = default_law(controller) if law is None else law
    if law == "paper":
        return make_tuner(controller, robot_name, gains=gains, policy=policy), baseline_params(**param_overrides)
    if policy is not None:
        raise ValueError(f"a policy file applies to the drl controller only, not to {controller!r}")
    if controller == "fixed":
        tuner = FixedGains(gains if gains is not None else compliance_gains(robot_name, plant))
    elif gains is not None:
        raise ValueError(f"explicit gains apply to the fixed controller only, not to {controller!r}")
    else:
        tuner = compliance_fuzzy(robot_name, plant)
    return tuner, compliance_params(**{**compliance_tuned_params(robot_name, plant), **param_overrides})
