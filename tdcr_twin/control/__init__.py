"""Controllers that run unchanged on the PCC plant, the MuJoCo twin and the real robot.

NumPy only: nothing here imports MuJoCo or torch, so the controller tested in simulation is
the one that drives the hardware.
"""

from .fuzzy import FuzzyGainTuner
from .inner import TensionPI, TensionPIParams
from .mtj import Gains, MTJController, MTJParams
from .online_jacobian import OnlineJacobianController, OnlineJacobianParams
from .slack import SLACK_STRATEGIES, SlackHandler
from .tuners import FixedGains, GainTuner, ScaledGains

__all__ = ["FixedGains", "FuzzyGainTuner", "GainTuner", "Gains", "MTJController", "MTJParams",
           "OnlineJacobianController", "OnlineJacobianParams", "SLACK_STRATEGIES", "ScaledGains", "SlackHandler",
           "TensionPI", "TensionPIParams", "build_controller"]


def build_controller(robot, params):
    """The controller that ``params`` are for: ``MTJController`` for ``MTJParams``,
    ``OnlineJacobianController`` for ``OnlineJacobianParams`` (what ``baselines.make_controller``
    returns beside the tuner)."""
    if isinstance(params, OnlineJacobianParams):
        return OnlineJacobianController(robot, params)
    if isinstance(params, MTJParams):
        return MTJController(robot, params)
    raise TypeError(f"no controller takes {type(params).__name__}; expected MTJParams or OnlineJacobianParams")
