"""Factories of the DDPG training: environment, networks, exploration, loss, replay buffer.

Importable on its own (``from training.factories import make_env``) so that worker processes
can build environments: TorchRL starts workers with the spawn method.
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import Compose, GymEnv, InitTracker, RewardSum, StepCounter, TransformedEnv
from torchrl.modules import MLP, AdditiveGaussianModule, OrnsteinUhlenbeckProcessModule, TanhModule, ValueOperator
from torchrl.objectives import DDPGLoss, SoftUpdate

ENV_NAME = "tdcr_twin.envs:tdcr_twin/MTJGainTuning-v0"
HIDDEN = 36  # the paper's layer width


def make_env(env_kwargs: dict, seed: int | None = None) -> TransformedEnv:
    """The gain-tuning environment as a TorchRL env, with step counter, episode-start flags
    and the episode return (``episode_reward``)."""
    env = TransformedEnv(GymEnv(ENV_NAME, **env_kwargs), Compose(StepCounter(), InitTracker(), RewardSum()))
    if seed is not None:
        env.set_seed(seed)
    return env


def make_actor(env) -> TensorDictSequential:
    """The paper's actor: three fully connected layers of 36 ReLU units, 9 outputs squashed by
    tanh and scaled to the action bounds ([-1, 1], the environment maps them to gains)."""
    n_obs = env.observation_spec["observation"].shape[-1]
    n_act = env.action_spec.shape[-1]
    mlp = MLP(in_features=n_obs, out_features=n_act, num_cells=[HIDDEN] * 3, activation_class=nn.ReLU)
    small_last_layer(mlp)
    return TensorDictSequential(
        TensorDictModule(mlp, in_keys=["observation"], out_keys=["action_raw"]),
        TanhModule(in_keys=["action_raw"], out_keys=["action"], spec=env.action_spec),
    )


def small_last_layer(net: nn.Module, bound: float = 3e-3) -> None:
    """Lillicrap et al. 2015: the last layer's weights and biases from U(-3e-3, 3e-3), so the
    first actions are near 0 (here: the tuned fixed gains) and the first Q estimates near 0."""
    last = [m for m in net.modules() if isinstance(m, nn.Linear)][-1]
    nn.init.uniform_(last.weight, -bound, bound)
    nn.init.uniform_(last.bias, -bound, bound)


class CriticNet(nn.Module):
    """The paper's critic: the state through 2 x 36 ReLU, the action through 1 x 36 ReLU,
    concatenated, 2 x 36 ReLU, one output."""

    def __init__(self, n_obs: int, n_act: int):
        super().__init__()
        self.state = nn.Sequential(nn.Linear(n_obs, HIDDEN), nn.ReLU(), nn.Linear(HIDDEN, HIDDEN), nn.ReLU())
        self.action = nn.Sequential(nn.Linear(n_act, HIDDEN), nn.ReLU())
        self.head = nn.Sequential(nn.Linear(2 * HIDDEN, HIDDEN), nn.ReLU(), nn.Linear(HIDDEN, HIDDEN), nn.ReLU(),
                                  nn.Linear(HIDDEN, 1))
        small_last_layer(self.head)

    def forward(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.head(torch.cat([self.state(observation), self.action(action)], dim=-1))


def make_critic(env) -> ValueOperator:
    n_obs = env.observation_spec["observation"].shape[-1]
    n_act = env.action_spec.shape[-1]
    return ValueOperator(CriticNet(n_obs, n_act), in_keys=["observation", "action"])


def make_exploration(actor, env, cfg: dict) -> tuple[TensorDictSequential, nn.Module]:
    """The actor followed by annealed exploration noise: Gaussian (``"gaussian"``) or
    Ornstein-Uhlenbeck (``"ou"``, the original DDPG's). Call ``noise.step(frames)``."""
    if cfg["kind"] == "gaussian":
        noise = AdditiveGaussianModule(spec=env.action_spec, sigma_init=cfg["sigma_init"], sigma_end=cfg["sigma_end"],
                                       annealing_num_steps=cfg["annealing_frames"])
    elif cfg["kind"] == "ou":
        noise = OrnsteinUhlenbeckProcessModule(spec=env.action_spec, sigma=cfg["sigma_init"],
                                               annealing_num_steps=cfg["annealing_frames"])
    else:
        raise ValueError(f"exploration kind must be 'gaussian' or 'ou', got {cfg['kind']!r}")
    return TensorDictSequential(actor, noise), noise


def make_loss(actor, critic, cfg: dict) -> tuple[DDPGLoss, SoftUpdate]:
    loss = DDPGLoss(actor, critic, delay_actor=True, delay_value=True, loss_function="l2")
    loss.make_value_estimator(gamma=cfg["gamma"])
    return loss, SoftUpdate(loss, tau=cfg["tau"])


def make_replay_buffer(size: int, batch_size: int) -> TensorDictReplayBuffer:
    return TensorDictReplayBuffer(storage=LazyTensorStorage(size), batch_size=batch_size)


def ddpg_update(rb, loss, target, opt_actor, opt_critic) -> None:
    """One DDPG update: a batch from ``rb``, back-propagation of loss_actor + loss_value only
    (the loss tensordict holds other entries that are not meant to carry gradients), both
    optimizers, then the soft target update."""
    td = loss(rb.sample())
    opt_actor.zero_grad()
    opt_critic.zero_grad()
    (td["loss_actor"] + td["loss_value"]).backward()
    opt_actor.step()
    opt_critic.step()
    target.step()
