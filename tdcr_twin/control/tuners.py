"""Gain tuners: agent state (eq. 13: tip x, y, z, errors e_x, e_y, e_z, tensions T1..T6) ->
the nine MTJ gains (eq. 14: K_P, K_I, K_D per axis). Fixed gains, the fuzzy tuner and the
DDPG actor all satisfy this interface."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .mtj import Gains

__all__ = ["GainTuner", "FixedGains", "ScaledGains", "agent_state"]


def agent_state(tip_m, error_m, tensions_n) -> np.ndarray:
    """Eq. 13: (12,) = x, y, z [m], e_x, e_y, e_z [m], T1..T6 [N]."""
    return np.concatenate([np.asarray(tip_m, float), np.asarray(error_m, float), np.asarray(tensions_n, float)])


class GainTuner(Protocol):
    def reset(self) -> None: ...

    def gains(self, state: np.ndarray, error_rate_m_s: np.ndarray) -> Gains: ...


class FixedGains:
    """The same nine gains at every step."""

    def __init__(self, gains: Gains):
        if not isinstance(gains, Gains):
            raise TypeError("FixedGains needs a Gains")
        self._gains = gains

    def reset(self) -> None:
        pass

    def gains(self, state, error_rate_m_s) -> Gains:
        return self._gains


class ScaledGains:
    """Another tuner's gains, every one times ``factor``: the same controller on a plant
    ``factor`` times more compliant (the gain margin the baselines are tuned with)."""

    def __init__(self, tuner: GainTuner, factor: float):
        try:
            ok = bool(np.isfinite(factor) and factor > 0)
        except TypeError:
            ok = False
        if not ok:
            raise ValueError(f"gain factor must be a finite number > 0, got {factor!r}")
        self.tuner, self.factor = tuner, float(factor)

    def reset(self) -> None:
        self.tuner.reset()

    def gains(self, state, error_rate_m_s=None) -> Gains:
        return self.tuner.gains(state, error_rate_m_s).scaled(self.factor)
