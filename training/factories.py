"""Factories of the DDPG training: environment, networks, exploration, loss, replay buffer,
the agent that holds them (``Agent``), and the learner process's torch set-up.

Importable on its own (``from training.factories import make_env``) so that worker processes
can build environments: TorchRL starts workers with the spawn method.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.collectors import Collector, MultiAsyncCollector, MultiSyncCollector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import Compose, GymEnv, InitTracker, RewardSum, StepCounter, TransformedEnv
from torchrl.modules import MLP, AdditiveGaussianModule, OrnsteinUhlenbeckProcessModule, TanhModule, ValueOperator
from torchrl.objectives import DDPGLoss, SoftUpdate

from training.config import HIDDEN, LAYERS, env_arguments
from training.threads import THREAD_VARS

ENV_NAME = "tdcr_twin.envs:tdcr_twin/MTJGainTuning-v0"


def make_env(env_kwargs: dict, seed: int | None = None) -> TransformedEnv:
    """The gain-tuning environment as a TorchRL env, with step counter, episode-start flags
    and the episode return (``episode_reward``); ``env_kwargs`` as ``env_arguments`` takes them."""
    env = TransformedEnv(GymEnv(ENV_NAME, **env_arguments(env_kwargs)), Compose(StepCounter(), InitTracker(), RewardSum()))
    if seed is not None:
        env.set_seed(seed)
    return env


class WorkerCollector(Collector):
    """The one-environment collector inside a worker (a TorchRL process worker or a Ray actor):
    one torch thread (two cores here: more threads per worker oversubscribe them and make torch
    about 15x slower), torch's generator seeded by ``set_seed`` with the environment's seed (as
    TorchRL's process workers do; Ray actors otherwise all start from torch's default seed and
    draw the same exploration noise), and a one-line repr (Ray prefixes every log line of an
    actor with it)."""

    threads = 1

    def __init__(self, *args, **kwargs):
        torch.set_num_threads(self.threads)
        super().__init__(*args, **kwargs)

    def set_seed(self, seed: int, static_seed: bool = False) -> int:
        out = super().set_seed(seed, static_seed=static_seed)
        torch.manual_seed(seed)
        return out

    def __repr__(self) -> str:
        return f"WorkerCollector(worker={getattr(self, 'worker_idx', None)})"


def worker_thread_vars() -> dict[str, str]:
    """The thread variables every worker starts with, whatever this process's environment:
    one OpenMP/BLAS thread (``WorkerCollector.threads``). They size the pools that torch can
    resize later (``torch.set_num_threads``) and NumPy's OpenBLAS pool, which nothing resizes
    after import. A Ray actor gets them through its ``runtime_env``, a worker process from the
    environment it is started in (``make_collector``): without them a process worker inherits
    this process's (``OMP_NUM_THREADS=2`` in a shell gives it two), a Ray actor never does."""
    return {var: str(WorkerCollector.threads) for var in THREAD_VARS}


class _LearnerThreads:
    """Keeps this (the learner's) process's torch thread count through a TorchRL multi-process
    collector's start and shutdown (see ``LearnerMultiSyncCollector``)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("num_threads", torch.get_num_threads())
        super().__init__(*args, **kwargs)

    def shutdown(self, *args, **kwargs):
        threads = torch.get_num_threads()
        try:
            return super().shutdown(*args, **kwargs)
        finally:
            torch.set_num_threads(threads)


class LearnerMultiSyncCollector(_LearnerThreads, MultiSyncCollector):
    """TorchRL's ``MultiSyncCollector`` that leaves this (the learner's) process's torch thread
    count alone. TorchRL's sets it to ``torch.get_num_threads() - workers`` (at least 1) when it
    starts its processes and adds the workers back (up to the count at import) at shutdown;
    Ray's collector changes nothing. A learner that ran at 2 threads behind Ray actors then
    runs at 1 behind worker processes; its matrix products split differently over 1 and 2
    threads, round differently in the last bit, and the same batches give weights that
    differ by about 1e-7 after 20 updates (measured: 45 of 480 observations of the next batch
    differed by up to 6e-8 between the backends). The learner keeps the count it was given
    (``threads`` of train_ddpg.py's config), so both backends learn bit for bit the same."""


class LearnerMultiAsyncCollector(_LearnerThreads, MultiAsyncCollector):
    """TorchRL's ``MultiAsyncCollector`` (workers keep collecting while the learner updates:
    ``collector.backend="async"``) with the learner's thread count kept as above."""


def make_actor(env) -> TensorDictSequential:
    """The paper's actor: three fully connected layers of 36 ReLU units, 9 outputs squashed by
    tanh and scaled to the action bounds ([-1, 1], the environment maps them to gains)."""
    n_obs = env.observation_spec["observation"].shape[-1]
    n_act = env.action_spec.shape[-1]
    mlp = MLP(in_features=n_obs, out_features=n_act, num_cells=[HIDDEN] * LAYERS, activation_class=nn.ReLU)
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


def make_networks(env):
    """The paper's actor and critic for ``env``, their lazy shapes initialized."""
    actor, critic = make_actor(env), make_critic(env)
    with torch.no_grad():
        td = env.fake_tensordict()
        actor(td)
        critic(td)
    return actor, critic


def make_exploration(actor, env, cfg: dict) -> tuple[TensorDictSequential, nn.Module]:
    """The actor followed by annealed exploration noise: Gaussian (``"gaussian"``) or
    Ornstein-Uhlenbeck (``"ou"``, the original DDPG's). Call ``noise.step(frames)``."""
    if cfg["kind"] == "gaussian":
        noise = AdditiveGaussianModule(spec=env.action_spec, sigma_init=cfg["sigma_init"], sigma_end=cfg["sigma_end"],
                                       annealing_num_steps=cfg["annealing_frames"])
    elif cfg["kind"] == "ou":
        # OU anneals a factor eps on its noise from 1 to eps_end: sigma_init -> sigma_end.
        noise = OrnsteinUhlenbeckProcessModule(spec=env.action_spec, sigma=cfg["sigma_init"], eps_init=1.0,
                                               eps_end=cfg["sigma_end"] / cfg["sigma_init"],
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


class DirectDDPG:
    """The DDPG update of TorchRL's ``DDPGLoss(delay_actor=True, delay_value=True,
    loss_function="l2")`` + TD(0) + ``SoftUpdate`` + Adam, written directly on the actor's
    and critic's modules: the same maths (``tests/training/test_train_ddpg.py`` checks equal losses and
    equal parameters after updates), without the tensordict functional-parameter swaps that
    took about 80 % of TorchRL's 4 ms per update here (profiled: ``to_module`` in the loss's
    forward and target update), and with the fused Adam.

    y = r + gamma (1 - terminated) Q'(s', mu'(s')); loss_value = mean (Q(s, a) - y)^2;
    loss_actor = -mean Q(s, mu(s)) with the critic held fixed; one backward pass of their
    sum, both Adam steps, then target <- target + tau (online - target).
    """

    def __init__(self, actor, critic, cfg: dict):
        import copy

        mlp = actor[0].module  # TensorDictModule(MLP) then TanhModule
        tanh = actor[1]
        self._low, self._high = tanh.action_low, tanh.action_high  # TanhModule's buffers
        self.actor, self.critic = mlp, critic.module
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.gamma, self.tau = float(cfg["gamma"]), float(cfg["tau"])
        self.action_l2 = float(cfg.get("action_l2", 0.0))
        # Options of Fujimoto et al. 2018 (TD3) against the critic's overestimation: a second
        # critic, the target the smaller of the two target critics; noise on the target action.
        self.twin_q, self.target_noise = bool(cfg.get("twin_q", False)), float(cfg.get("target_noise", 0.0))
        critics, targets = [self.critic], [self.critic_target]
        if self.twin_q:
            self.critic2 = CriticNet(self.critic.state[0].in_features, self.critic.action[0].in_features)
            self.critic2_target = copy.deepcopy(self.critic2).requires_grad_(False)
            critics.append(self.critic2)
            targets.append(self.critic2_target)
        self._critic_params = [p for c in critics for p in c.parameters()]
        self._actor_params = list(self.actor.parameters())
        # The fused (one kernel) Adam: 0.11 ms for both steps against 0.49 ms for the default loop.
        self.opt_actor = torch.optim.Adam(self._actor_params, lr=cfg["lr_actor"], fused=True)
        self.opt_critic = torch.optim.Adam(self._critic_params, lr=cfg["lr_critic"], fused=True)
        self._online = self._actor_params + self._critic_params
        self._target = list(self.actor_target.parameters()) + [p for c in targets for p in c.parameters()]

    def _squash(self, x: torch.Tensor) -> torch.Tensor:
        """TanhModule's map to the action bounds."""
        return self._low + (self._high - self._low) * (x.tanh() + 1) / 2

    def losses(self, batch) -> tuple[torch.Tensor, torch.Tensor]:
        s, a = batch["observation"], batch["action"]
        nxt = batch["next"]
        with torch.no_grad():
            s2 = nxt["observation"]
            a2 = self._squash(self.actor_target(s2))
            if self.target_noise:
                eps = (torch.randn_like(a2) * self.target_noise).clamp(-2 * self.target_noise, 2 * self.target_noise)
                a2 = torch.maximum(torch.minimum(a2 + eps, self._high), self._low)
            q2 = self.critic_target(s2, a2)
            if self.twin_q:
                q2 = torch.minimum(q2, self.critic2_target(s2, a2))
            y = nxt["reward"] + self.gamma * (~nxt["terminated"]).float() * q2
        loss_value = (self.critic(s, a) - y).pow(2).mean()
        if self.twin_q:
            loss_value = loss_value + (self.critic2(s, a) - y).pow(2).mean()
        for p in self._critic_params:
            p.requires_grad_(False)
        mu = self._squash(self.actor(s))
        loss_actor = -self.critic(s, mu).mean()
        if self.action_l2:  # a pull towards the action 0 (the baseline gains of a residual map)
            loss_actor = loss_actor + self.action_l2 * mu.pow(2).sum(-1).mean()
        for p in self._critic_params:
            p.requires_grad_(True)
        return loss_actor, loss_value

    def update(self, batch, actor: bool = True) -> None:
        """One update; ``actor=False``: the critic's only (the actor and its target held)."""
        loss_actor, loss_value = self.losses(batch)
        self.opt_actor.zero_grad()
        self.opt_critic.zero_grad()
        (loss_actor + loss_value if actor else loss_value).backward()
        if actor:
            self.opt_actor.step()
        self.opt_critic.step()
        with torch.no_grad():
            if actor:
                torch._foreach_lerp_(self._target, self._online, self.tau)
            else:
                torch._foreach_lerp_(self._target[len(self._actor_params):], self._critic_params, self.tau)

    def _parts(self) -> tuple[str, ...]:
        twin = ("critic2", "critic2_target") if self.twin_q else ()
        return ("actor", "critic", "actor_target", "critic_target", "opt_actor", "opt_critic") + twin

    def state_dict(self) -> dict:
        return {k: getattr(self, k).state_dict() for k in self._parts()}

    def load_state_dict(self, state: dict) -> None:
        for k in self._parts():
            getattr(self, k).load_state_dict(state[k])


class TorchRLDDPG:
    """The same update through TorchRL's DDPGLoss and SoftUpdate (``ddpg.update="torchrl"``)."""

    def __init__(self, actor, critic, cfg: dict):
        if cfg.get("action_l2", 0.0) or cfg.get("twin_q", False) or cfg.get("target_noise", 0.0):
            raise ValueError("ddpg.action_l2, twin_q and target_noise need ddpg.update='direct'")
        self.loss, self.target = make_loss(actor, critic, cfg)
        self.opt_actor = torch.optim.Adam(self.loss.actor_network_params.flatten_keys().values(), lr=cfg["lr_actor"])
        self.opt_critic = torch.optim.Adam(self.loss.value_network_params.flatten_keys().values(), lr=cfg["lr_critic"])

    def update(self, batch, actor: bool = True) -> None:
        if not actor:
            raise ValueError("ddpg.actor_delay_frames needs ddpg.update='direct'")
        td = self.loss(batch)
        self.opt_actor.zero_grad()
        self.opt_critic.zero_grad()
        (td["loss_actor"] + td["loss_value"]).backward()
        self.opt_actor.step()
        self.opt_critic.step()
        self.target.step()

    def state_dict(self) -> dict:
        return {"loss": self.loss.state_dict(), "opt_actor": self.opt_actor.state_dict(),
                "opt_critic": self.opt_critic.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        self.opt_actor.load_state_dict(state["opt_actor"])
        self.opt_critic.load_state_dict(state["opt_critic"])


def make_updater(actor, critic, cfg: dict):
    """``cfg["update"]``: ``"direct"`` (default, DirectDDPG) or ``"torchrl"`` (TorchRLDDPG)."""
    kind = cfg.get("update", "direct")
    if kind == "direct":
        return DirectDDPG(actor, critic, cfg)
    if kind == "torchrl":
        return TorchRLDDPG(actor, critic, cfg)
    raise ValueError(f"ddpg.update must be 'direct' or 'torchrl', got {kind!r}")


def set_up_torch(threads: int, seed: int) -> None:
    """This (the learner's) process: ``threads`` torch threads (every worker sets its own:
    ``WorkerCollector``), TorchRL's INFO lines (storage set-up) silenced, and torch's generator
    seeded: it draws the networks' initial weights, the exploration noise and the replay
    buffer's samples (and, for the local collector, the random actions). Nothing in training
    draws from NumPy's or Python's global random state: they are not seeded."""
    torch.set_num_threads(int(threads))
    logging.getLogger("torchrl").setLevel(logging.WARNING)
    torch.manual_seed(seed)


@dataclass
class Agent:
    """The learner: the actor and critic, the exploring policy (the actor and its noise, which
    ``noise.step(frames)`` anneals) and the DDPG updater (loss, target networks, optimizers)."""

    actor: TensorDictSequential
    critic: ValueOperator
    explore: TensorDictSequential
    noise: nn.Module
    updater: DirectDDPG | TorchRLDDPG

    def finite(self) -> bool:
        """Whether every weight of the actor and the critic is finite."""
        params = list(self.actor.parameters()) + list(self.critic.parameters())
        return all(bool(torch.isfinite(q).all()) for q in params)

