"""DRL-MTJ: the trained DDPG actor as a gain tuner, in NumPy (no torch at run time).

The training script exports the actor to one ``.npz`` file: the weights of its four linear
layers and a JSON config with everything the forward pass needs to reproduce the training
environment's mapping, observation scaling -> actor -> action levels -> gains:

    tuner = DRLGainTuner.load("policies/drl_mtj_default.npz")
    gains = tuner.gains(agent_state(tip, error, tensions), error_rate)
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .mtj import Gains

__all__ = ["DRLGainTuner", "FORMAT", "gains_from_levels", "save_actor"]

FORMAT = "tdcr-twin-actor-1"


def gains_from_levels(levels, low, high, log) -> Gains:
    """Action levels (9,) in [-1, 1] -> gains: low (high / low) ** u where ``log`` (and low > 0),
    else low + u (high - low), with u = (level + 1) / 2. The map of the gain-tuning environment
    and of the exported actor."""
    u = (np.clip(np.asarray(levels, dtype=float), -1.0, 1.0) + 1.0) / 2.0
    lin = low + u * (high - low)
    lo, hi = np.where(log, low, 1.0), np.where(log, high, 1.0)
    return Gains.from_vector(np.where(log, lo * (hi / lo) ** u, lin))


def save_actor(path, weights: list[tuple[np.ndarray, np.ndarray]], config: dict) -> Path:
    """Write an actor file: ``weights`` [(W (out, in), b (out,)), ...] of ReLU layers (tanh on
    the last), ``config`` with ``obs_scale`` (12,), ``obs_clip`` (12, 2), ``gain_low``,
    ``gain_high`` (9,), ``gain_log`` (9,) and free-form provenance."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {f"W{i}": np.asarray(W, np.float32) for i, (W, _) in enumerate(weights)}
    arrays.update({f"b{i}": np.asarray(b, np.float32) for i, (_, b) in enumerate(weights)})
    cfg = {"format": FORMAT, "layers": len(weights), **config}
    np.savez(path, config=np.array(json.dumps(cfg)), **arrays)
    return path


class DRLGainTuner:
    """Gains from the exported actor: obs = clip(state * obs_scale), a = tanh(MLP(obs)),
    gains = low * (high / low) ** ((a + 1) / 2) where log-scaled, else linear in a."""

    def __init__(self, weights, config: dict):
        self.weights = [(np.asarray(W, float), np.asarray(b, float)) for W, b in weights]
        self.config = config
        self.obs_scale = np.asarray(config["obs_scale"], float)
        self.obs_clip = np.asarray(config["obs_clip"], float)
        self.low, self.high = np.asarray(config["gain_low"], float), np.asarray(config["gain_high"], float)
        self.log = np.asarray(config["gain_log"], bool)
        n_in = self.weights[0][0].shape[1]
        if self.obs_scale.shape != (n_in,) or self.low.shape != (9,) or self.weights[-1][0].shape[0] != 9:
            raise ValueError(f"actor file does not fit: {n_in} inputs, obs_scale {self.obs_scale.shape}, "
                             f"{self.weights[-1][0].shape[0]} outputs")

    @classmethod
    def load(cls, path) -> "DRLGainTuner":
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as f:
                config = json.loads(str(f["config"]))
                n = int(config["layers"])
                weights = [(f[f"W{i}"], f[f"b{i}"]) for i in range(n)]
        except (OSError, KeyError, ValueError) as exc:
            raise ValueError(f"cannot read actor file {path}: {exc}") from exc
        if config.get("format") != FORMAT:
            raise ValueError(f"{path} is not a {FORMAT} actor file (format {config.get('format')!r})")
        return cls(weights, config)

    def reset(self) -> None:
        pass

    def action(self, state) -> np.ndarray:
        """Action levels (9,) in [-1, 1] for an agent state (eq. 13, unscaled)."""
        x = np.asarray(state, float) * self.obs_scale
        if not np.all(np.isfinite(x)):
            raise ValueError(f"agent state must be finite, got {state}")
        x = np.clip(x, self.obs_clip[:, 0], self.obs_clip[:, 1])
        for W, b in self.weights[:-1]:
            x = np.maximum(W @ x + b, 0.0)
        W, b = self.weights[-1]
        return np.tanh(W @ x + b)

    def gains(self, state, error_rate_m_s=None) -> Gains:
        return gains_from_levels(self.action(state), self.low, self.high, self.log)
