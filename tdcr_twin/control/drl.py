"""DRL-MTJ: the trained DDPG actor as a gain tuner, in NumPy (no torch at run time).

The training script exports the actor to one ``.npz`` file: the weights of its four linear
layers and a JSON config with everything the forward pass needs to reproduce the training
environment's mapping, observation scaling -> actor -> action levels -> gains:

    tuner = DRLGainTuner.load("policies/drl_mtj_default.npz")
    gains = tuner.gains(agent_state(tip, error, tensions), error_rate)

Two action maps (config ``action_map``): ``"levels"`` (the first actors': each level picks a
gain within (low, high), ``gains_from_levels``) and ``"log_residual"`` (a factor on a baseline,
``gains_from_residual``: the action 0 is the baseline, +-1 is ``gain_decades`` / 2 decades
above or below it). The config's ``law`` ("paper" unless it says otherwise) is the MTJ law
the gains are for, ``inputs`` ("state", or "state+error_rate") what the actor reads; with a
``max_level_step`` the applied levels follow the actor's output at that rate and are its last
nine inputs (the tuner keeps them; ``reset`` sets them to 0). With a ``history`` ({"steps": H,
"stride": s}) the actor also reads what identifies the plant it runs on: ``StateHistory``'s H
samples, s periods apart, of the error, the tip's motion and the tension change over each
stride (after the error rate, before the levels; the tuner keeps them, one ``gains`` call a
period). An ``envelope`` (tension and
error bounds of the states it trained in) makes the tuner set the action 0 (for a residual
map: the baseline gains) outside it: a learned schedule extrapolates to states it never saw
(a shipped actor drove two target-to-target moves of the workspace benchmark, which start
far from the target and saturate tensions, into divergence that the baseline holds).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .mtj import Gains

__all__ = ["ACTION_MAPS", "DRLGainTuner", "FORMAT", "INPUTS", "StateHistory", "gains_from_levels", "gains_from_residual",
           "save_actor"]

FORMAT = "tdcr-twin-actor-1"
ACTION_MAPS = ("levels", "log_residual")
INPUTS = ("state", "state+error_rate")


def gains_from_levels(levels, low, high, log) -> Gains:
    """Action levels (9,) in [-1, 1] -> gains: low (high / low) ** u where ``log`` (and low > 0),
    else low + u (high - low), with u = (level + 1) / 2. The map of the gain-tuning environment
    and of the exported actor."""
    u = (np.clip(np.asarray(levels, dtype=float), -1.0, 1.0) + 1.0) / 2.0
    lin = low + u * (high - low)
    lo, hi = np.where(log, low, 1.0), np.where(log, high, 1.0)
    return Gains.from_vector(np.where(log, lo * (hi / lo) ** u, lin))


def gains_from_residual(levels, base, decades: float, offset) -> Gains:
    """Action levels (9,) in [-1, 1] -> gains (base + offset) 10 ** (decades / 2 level) - offset,
    at least 0: a log-scale residual around ``base`` spanning ``decades`` decades. ``offset``
    (9,) lets a zero baseline gain (a K_D of 0) move on the same log scale: the level 0 is
    exactly ``base``, -1 reaches 0 where ``(base + offset) 10 ** (-decades / 2) < offset``."""
    a = np.clip(np.asarray(levels, dtype=float), -1.0, 1.0)
    base, offset = np.asarray(base, dtype=float), np.asarray(offset, dtype=float)
    return Gains.from_vector(np.maximum((base + offset) * 10.0 ** (0.5 * decades * a) - offset, 0.0))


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


class StateHistory:
    """What identifies the plant, from the agent states (eq. 13) of past periods: a delay, friction
    or compliance shows in how the tip moved for the tension changes that moved it.

    ``push(state)`` once a control period; it returns (``steps`` * (6 + n),): for k = 1..steps,
    oldest last, the error e [m] of the state k ``stride`` periods back, the tip's motion [m] and
    the tension change [N] over the stride that ended there (k - 1 strides back). Before a whole
    window has been pushed the first state stands in for the missing ones (motion 0), as after
    ``reset``."""

    def __init__(self, steps: int, stride: int, n_tendons: int = 6):
        for name, v in (("steps", steps), ("stride", stride), ("n_tendons", n_tendons)):
            if not (isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= 1):
                raise ValueError(f"history {name} must be an integer >= 1, got {v!r}")
        self.steps, self.stride, self.n = int(steps), int(stride), int(n_tendons)
        self.size = self.steps * (6 + self.n)
        self.reset()

    def reset(self) -> None:
        self._buf: list[np.ndarray] = []

    def push(self, state) -> np.ndarray:
        s = np.asarray(state, dtype=float).reshape(-1)
        if s.shape != (6 + self.n,):
            raise ValueError(f"agent state must have {6 + self.n} entries, got shape {np.shape(state)}")
        keep = self.steps * self.stride + 1
        self._buf = (self._buf or [s] * keep)[-(keep - 1):] + [s]
        out = []
        for k in range(1, self.steps + 1):
            old, new = self._buf[-1 - k * self.stride], self._buf[-1 - (k - 1) * self.stride]
            out.append(np.concatenate([old[3:6], new[0:3] - old[0:3], new[6:] - old[6:]]))
        return np.concatenate(out)

    def scale(self, error_unit_m: float, tension_unit_n: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Observation scale and clip (low, high) of ``push``'s output: errors and tip motions
        / ``error_unit_m``, tension changes / ``tension_unit_n``, each clipped to [-10, 10]."""
        one = np.r_[np.full(6, 1 / error_unit_m), np.full(self.n, 1 / tension_unit_n)]
        return np.tile(one, self.steps), np.full(self.size, -10.0), np.full(self.size, 10.0)


class DRLGainTuner:
    """Gains from the exported actor: obs = clip(inputs * obs_scale), a = tanh(MLP(obs)),
    gains from a by the config's action map (``gains_from_levels`` or ``gains_from_residual``)."""

    def __init__(self, weights, config: dict):
        self.weights = [(np.asarray(W, float), np.asarray(b, float)) for W, b in weights]
        self.config = config
        self.law = config.get("law", "paper")
        self.action_map = config.get("action_map", "levels")
        self.inputs = config.get("inputs", "state")
        if self.action_map not in ACTION_MAPS or self.inputs not in INPUTS:
            raise ValueError(f"actor file: unknown action_map {self.action_map!r} or inputs {self.inputs!r}")
        self.obs_scale = np.asarray(config["obs_scale"], float)
        self.obs_clip = np.asarray(config["obs_clip"], float)
        if self.action_map == "levels":
            self.low, self.high = np.asarray(config["gain_low"], float), np.asarray(config["gain_high"], float)
            self.log = np.asarray(config["gain_log"], bool)
            n_gains = self.low.shape
        else:
            self.base, self.offset = np.asarray(config["gain_base"], float), np.asarray(config["gain_offset"], float)
            self.decades = float(config["gain_decades"])
            n_gains = self.base.shape
        self.envelope = config.get("envelope")
        self.outside = 0  # steps with the baseline gains: the state outside the training envelope
        self.max_level_step = config.get("max_level_step")
        if self.max_level_step is not None and self.action_map != "log_residual":
            raise ValueError("actor file: max_level_step needs action_map 'log_residual'")
        self.level = np.zeros(9)
        h = config.get("history")
        try:
            self.history = None if h is None else StateHistory(h["steps"], h["stride"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"actor file: bad history {h!r}: {exc}") from exc
        n_in = self.weights[0][0].shape[1]
        n_state = (n_in - (3 if self.inputs == "state+error_rate" else 0) - (9 if self.max_level_step is not None else 0)
                   - (0 if self.history is None else self.history.size))
        if self.obs_scale.shape != (n_in,) or n_gains != (9,) or self.weights[-1][0].shape[0] != 9 or n_state != 12:
            raise ValueError(f"actor file does not fit: {n_in} inputs ({self.inputs}), obs_scale "
                             f"{self.obs_scale.shape}, {self.weights[-1][0].shape[0]} outputs")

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
        self.level = np.zeros(9)
        self.outside = 0
        if self.history is not None:
            self.history.reset()

    def in_envelope(self, state) -> bool:
        """Whether an agent state (eq. 13) lies in the envelope the actor was trained in (no
        envelope: always): every tension at most ``tension_max_n``, the error at most
        ``error_max_m``."""
        if not self.envelope:
            return True
        s = np.asarray(state, float)
        return bool(np.max(s[6:]) <= self.envelope["tension_max_n"]
                    and np.linalg.norm(s[3:6]) <= self.envelope["error_max_m"])

    def action(self, state, error_rate_m_s=None) -> np.ndarray:
        """Action levels (9,) in [-1, 1] for an agent state (eq. 13, unscaled) and, for an actor
        with ``inputs="state+error_rate"``, the error rate [m/s]."""
        x = np.asarray(state, float)
        if self.inputs == "state+error_rate":
            if error_rate_m_s is None:
                raise ValueError("this actor reads the error rate too: pass error_rate_m_s")
            x = np.concatenate([x, np.asarray(error_rate_m_s, float)])
        if self.history is not None:  # one call a period: the history advances
            x = np.concatenate([x, self.history.push(state)])
        if self.max_level_step is not None:
            x = np.concatenate([x, self.level])
        x = x * self.obs_scale
        if not np.all(np.isfinite(x)):
            raise ValueError(f"agent state must be finite, got {state}")
        x = np.clip(x, self.obs_clip[:, 0], self.obs_clip[:, 1])
        for W, b in self.weights[:-1]:
            x = np.maximum(W @ x + b, 0.0)
        W, b = self.weights[-1]
        return np.tanh(W @ x + b)

    def gains(self, state, error_rate_m_s=None) -> Gains:
        a = self.action(state, error_rate_m_s)
        if not self.in_envelope(state):  # a state it never trained in: the baseline (the action 0)
            a = np.zeros(9)
            self.outside += 1
        if self.action_map == "levels":
            return gains_from_levels(a, self.low, self.high, self.log)
        if self.max_level_step is not None:  # as the environment: the applied levels follow a at a bounded rate
            self.level = self.level + np.clip(a - self.level, -self.max_level_step, self.max_level_step)
            a = self.level
        return gains_from_residual(a, self.base, self.decades, self.offset)
