"""Controllers that run unchanged on the PCC plant, the MuJoCo twin and the real robot.

NumPy only: nothing here imports MuJoCo or torch, so the controller tested in simulation is
the one that drives the hardware.
"""

from .fuzzy import FuzzyGainTuner
from .inner import TensionPI, TensionPIParams
from .mtj import Gains, MTJController, MTJParams
from .slack import SLACK_STRATEGIES, SlackHandler
from .tuners import FixedGains, GainTuner, ScaledGains

__all__ = ["FixedGains", "FuzzyGainTuner", "GainTuner", "Gains", "MTJController", "MTJParams", "SLACK_STRATEGIES", "ScaledGains", "SlackHandler",
           "TensionPI", "TensionPIParams"]
