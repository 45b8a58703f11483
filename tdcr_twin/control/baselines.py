"""The two baselines of the paper, tuned: fixed-gain MTJ and Fuzzy-MTJ, per built-in arm.

Each was tuned by ``python training/tune_baselines.py --robot NAME`` (seed 0) on a training
path that is neither eq. 15 nor eq. 17: eight seeded minimum-jerk moves between random
one-plane bends (``trajectories.random_moves``), the worst of the PCC plant, the nominal twin
and the PCC plant with 1.5x the gains. The search records are ``training/results/``;
``docs/baselines.md`` describes them. The search chose the plain transpose Jacobian (h off):
with h the best grid cost was worse. Gains depend on the arm (its compliance sets the loop
gain): tune your own robot with ``training/tune_baselines.py --robot FILE.toml``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from .fuzzy import FuzzyGainTuner
from .mtj import Gains, MTJParams
from .tuners import FixedGains

__all__ = ["BASELINES", "COMPLIANCE_BASELINES", "CONTROLLERS", "DEFAULT_POLICY", "baseline_params", "compliance_gains",
           "compliance_params", "make_tuner", "shipped_policy"]

# Per robot: fixed gains in eq. 14 order (K_P x, y, z; K_I x, y, z; K_D x, y, z), and the
# fuzzy tuner's per-axis (low, high) of each gain and its input scales.
BASELINES = {'default': {'fixed': [2.373, 2.373, 4.801, 119.1, 119.1, 10.99, 0.0862, 0.0862, 0.1198],
             'fuzzy': {'ranges': {'kp': ([1.818, 1.818, 3.678], [2.901, 2.901, 5.869]),
                                  'ki': ([117.3, 117.3, 10.81], [147.3, 147.3, 13.58]),
                                  'kd': ([0.0, 0.0, 0.0], [0.1177, 0.1177, 0.1177])},
                       'e_scale_m': 0.002918,
                       'edot_scale_m_s': 0.1603}},
 'long': {'fixed': [1.922, 1.922, 2.018, 27.42, 27.42, 4.566, 0.002568, 0.002568, 0.0],
          'fuzzy': {'ranges': {'kp': ([1.344, 1.344, 1.411], [1.922, 1.922, 2.018]),
                               'ki': ([27.46, 27.46, 4.573], [27.86, 27.86, 4.638]),
                               'kd': ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])},
                    'e_scale_m': 0.008478,
                    'edot_scale_m_s': 0.04106}}}

CONTROLLERS = ("fixed", "fuzzy", "drl")

# Fixed gains of the compliance-normalized law (MTJParams(law="compliance"), eq. 14 order, in
# that law's units: K_P [-], K_I [1/s], K_D [s]), per robot and plant. Provisional: one set for
# every arm and plant, from the hold runs of docs/workspace_control.md, until the per-plant
# search on the training path generator replaces it.
COMPLIANCE_BASELINES = {robot: {plant: [0.2, 0.2, 0.2, 8.0, 8.0, 8.0, 0.0, 0.0, 0.0] for plant in ("pcc", "twin")}
                        for robot in ("default", "long")}

# The shipped DRL-MTJ actors, one per built-in arm that has one (training/train_ddpg.py;
# provenance in each file's config and in tdcr_twin/policies/drl_mtj_NAME.md).
POLICIES = Path(__file__).resolve().parents[1] / "policies"
DEFAULT_POLICY = POLICIES / "drl_mtj_default.npz"


def shipped_policy(robot_name: str) -> Path:
    """The shipped actor of ``robot_name``, or the default arm's if it has none."""
    own = POLICIES / f"drl_mtj_{robot_name}.npz"
    return own if own.exists() else DEFAULT_POLICY


def baseline_params(**overrides) -> MTJParams:
    """The MTJ parameters the baselines were tuned with (h off, 50 ms period)."""
    return MTJParams(**{"use_h": False, **overrides})


def compliance_params(**overrides) -> MTJParams:
    """MTJ parameters of the compliance-normalized law (h off, 50 ms period)."""
    return MTJParams(**{"use_h": False, "law": "compliance", **overrides})


def compliance_gains(robot_name: str, plant: str) -> Gains:
    """The compliance law's fixed gains for ``robot_name`` on ``plant`` ("pcc" or "twin")."""
    if plant not in ("pcc", "twin"):
        raise ValueError(f"plant must be 'pcc' or 'twin', got {plant!r}")
    return Gains.from_vector(COMPLIANCE_BASELINES.get(robot_name, COMPLIANCE_BASELINES["default"])[plant])


def _tuned(robot_name: str) -> dict:
    if robot_name in BASELINES:
        return BASELINES[robot_name]
    print(f"note: no tuned baseline for robot {robot_name!r}; using the default arm's "
          "(tune yours with training/tune_baselines.py --robot FILE.toml)", file=sys.stderr)
    return BASELINES["default"]


def make_tuner(name: str, robot_name: str = "default", *, gains: Gains | None = None, policy=None):
    """``"fixed"`` (the tuned gains of ``robot_name``, or ``gains``), ``"fuzzy"`` (its tuned
    Fuzzy-MTJ) or ``"drl"`` (the actor file ``policy``, default: the one shipped for the robot)."""
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; available: {list(CONTROLLERS)}")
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
    f = _tuned(robot_name)["fuzzy"]
    return FuzzyGainTuner(f["ranges"], e_scale_m=f["e_scale_m"], edot_scale_m_s=f["edot_scale_m_s"])
