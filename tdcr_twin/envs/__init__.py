"""Gymnasium environments of tdcr-twin.

``import tdcr_twin.envs`` registers ``tdcr_twin/MTJGainTuning-v0``;
``gymnasium.make("tdcr_twin.envs:tdcr_twin/MTJGainTuning-v0")`` imports this module first, so
worker processes (TorchRL's ``GymEnv`` with that string) can build it without an import of
their own. (Gymnasium 1.x has no plugin entry points any more.)
"""

from gymnasium.envs.registration import register, registry

ENV_ID = "tdcr_twin/MTJGainTuning-v0"


def register_envs() -> None:
    """Register the environments (idempotent)."""
    if ENV_ID not in registry:
        register(id=ENV_ID, entry_point="tdcr_twin.envs.gain_tuning:MTJGainTuningEnv")


register_envs()

__all__ = ["ENV_ID", "register_envs"]
