"""DDPG trained end to end under `jit`; TD3 is this with twin critics, a policy delay and target
smoothing switched on (`hrljax.agents.td3`).

Shape of a run (purejaxrl's `make_train`): `make_train(config, env)` returns a
`Trainer` whose `init(key)` builds the whole `OffPolicyState` and whose
`chunk(state)` advances it by `config.chunk_steps` env steps — each a vectorised env step
followed by `updates_per_step` gradient updates — as one compiled `lax.scan`. The host loop
only moves between chunks (to log, checkpoint, draw progress); `train(key)` runs every chunk
inside one jit, and `jax.vmap(train)` trains several seeds at once.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from hrljax.agents.common.acting import EpisodeStats, to_env_action
from hrljax.agents.common.checks import check_chunk_multiple, check_fields
from hrljax.agents.common.noise import OUState, gaussian_noise, ou_init, ou_reset, ou_step
from hrljax.agents.common.normalise import normalise, stats_init, stats_update
from hrljax.agents.common.replay import ReplayBuffer, replay_add, replay_init, replay_sample, transition
from hrljax.agents.common.trainer import Trainer
from hrljax.agents.ddpg.learner import LearnerState, attack_heads, make_learner
from hrljax.batching import seed_schedule
from hrljax.envs.base import Env
from hrljax.envs.wrappers import wrap
from hrljax.validation import validate


@dataclasses.dataclass(frozen=True)
class DDPGLearnerConfig:
    """One DDPG learner's hyperparameters: networks, optimisers, replay, exploration; everything of
    `DDPGConfig` but the run's length and env batch. A level of a hierarchy holds one (the
    hierarchy owns `num_envs`, `total_steps` and `chunk_steps`). Defaults from Spinning Up's DDPG
    (docs/studies/control.md, the control study's reference)."""

    learning_starts: int = 10_000
    """Env steps of uniform random actions before the policy acts and updates begin (Spinning Up `start_steps`)."""
    batch_size: int = 100
    """Transitions per gradient update."""
    buffer_size: int = 1_000_000
    """Replay capacity [transitions]."""
    gamma: float = 0.99
    """Discount factor."""
    tau: float = 0.005
    """Polyak rate: the target takes this fraction of the online weights per update (Spinning Up polyak 0.995)."""
    actor_lr: float = 1e-3
    """Adam learning rate of the actor."""
    critic_lr: float = 1e-3
    """Adam learning rate of the critic(s)."""
    actor_hidden: tuple[int, ...] = (256, 256)
    """Actor hidden widths."""
    critic_hidden: tuple[int, ...] = (256, 256)
    """Critic hidden widths."""
    exploration_noise: float = 0.1
    """Std of the exploration noise, in normalised action units ([−1, 1])."""
    exploration_noise_final: float | None = None
    """Std of the exploration noise once `exploration_decay_steps` have passed: it decays
    linearly from `exploration_noise` from the first update on (the Panda study §3.2: "we
    gradually decrease the randomness in the noise"). `None`: constant. Measured on
    `panda_reach_avoid` (5 seeds, 400k steps, experiments/README.md): 0.1 → 0 gave 96.2 % success
    and 10.2 % collisions against 96.8 % and 10.6 % with a constant 0.1."""
    exploration_decay_steps: int | None = None
    """Env steps, from `learning_starts`, over which the std falls to `exploration_noise_final`;
    None: the rest of the run (`total_steps − learning_starts`)."""
    noise: str = "gaussian"
    """Exploration noise process: `"gaussian"` or `"ou"` (Ornstein–Uhlenbeck, θ 0.15, dt 0.01)."""
    updates_per_step: int = 1
    """Gradient updates after each vectorised env step (a hierarchy's manager: after each decision)."""
    normalise_obs: bool = False
    """Feed the actor and critic running-normalised observations `(obs − mean) / std` (clipped
    to ±10), the statistics taken over every observation the run has seen
    (`hrljax.agents.common.normalise`, as in PPO and in the DDPG of Andrychowicz et al.
    2017). The buffer keeps raw observations; batches are normalised when sampled, with the
    statistics of the moment. False: raw observations (Spinning Up). Its effect on the Panda is
    measured in docs/studies/panda.md."""
    twin_critics: bool = False
    """TD3's clipped double Q."""
    policy_delay: int = 1
    """Critic updates per actor (and target) update; 2 in TD3."""
    target_noise: float = 0.0
    """Std of TD3's target policy smoothing noise (0: off)."""
    target_noise_clip: float = 0.5
    """Clip of the target smoothing noise."""

    def __post_init__(self):
        validate(self)  # types, finiteness and each field's range (hrljax.validation)
        check_fields(
            self,
            positive=["batch_size", "buffer_size", "actor_lr", "critic_lr", "updates_per_step", "policy_delay"],
            unit=["gamma", "tau"],
            nonnegative=["learning_starts", "exploration_noise", "target_noise", "target_noise_clip"],
            choices={"noise": ("gaussian", "ou")},
        )
        if self.exploration_noise_final is not None and not self.exploration_noise_final >= 0:
            raise ValueError(f"exploration_noise_final={self.exploration_noise_final!r}: expected >= 0 or None")


@dataclasses.dataclass(frozen=True)
class DDPGConfig(DDPGLearnerConfig):
    """DDPG hyperparameters: the learner's (`DDPGLearnerConfig`) and the run's; defaults from
    Spinning Up's DDPG (docs/studies/control.md, the control study's reference)."""

    num_envs: int = 1
    """Environments stepped in parallel (one vectorised step adds `num_envs` transitions)."""
    total_steps: int = 100_000
    """Env steps to train for, summed over the parallel envs."""
    chunk_steps: int = 1_000
    """Env steps per compiled chunk (a multiple of `num_envs`); the host logs between chunks."""

    def __post_init__(self):
        super().__post_init__()
        check_fields(self, positive=["num_envs", "total_steps", "chunk_steps"])
        check_chunk_multiple(self)


def noise_std(config: DDPGLearnerConfig, steps: jax.Array, total_steps: int) -> jax.Array:
    """float32 [] — the exploration noise std after `steps` env steps (int32 []):
    `exploration_noise`, decaying linearly to `exploration_noise_final` over the
    `exploration_decay_steps` after `learning_starts` (None: up to `total_steps`) when that is set."""
    start = jnp.float32(config.exploration_noise)
    if config.exploration_noise_final is None:
        return start
    span = (max(total_steps - config.learning_starts, 1) if config.exploration_decay_steps is None
            else max(config.exploration_decay_steps, 1))
    frac = jnp.clip((steps - config.learning_starts) / span, 0.0, 1.0)
    return start + (config.exploration_noise_final - start) * frac


@struct.dataclass
class OffPolicyState:
    """Everything a DDPG/TD3 run holds; checkpointing this pytree resumes the run exactly."""

    learner: LearnerState
    """Actor, critic, their targets and optimiser states (`hrljax.agents.ddpg.learner`)."""
    buffer: ReplayBuffer
    """On-device replay buffer."""
    env_state: Any
    """Batched env State [num_envs]."""
    noise: OUState
    """OU process state [num_envs, act_dim] (unused with Gaussian noise)."""
    episodes: EpisodeStats
    """Running episode statistics for logging."""
    key: jax.Array
    """The run's PRNG key (split every step; never reused)."""
    steps: jax.Array
    """int32 [] env steps taken so far (summed over envs)."""
    obs_stats: Any = None
    """`RunningStats` [obs_dim] of every observation seen,
    with `normalise_obs`; None without (so runs without it keep their old checkpoint layout)."""

    @property
    def updates(self) -> jax.Array:
        """int32 [] critic updates so far."""
        return self.learner.updates


def _make_explore(config: DDPGConfig, learner: Any, inputs: Any):
    """`explore(ts, key) -> (action [num_envs, act_dim], OU state)`: uniform actions before
    `learning_starts`, then the actor's plus Gaussian or OU noise (`noise_std`), clipped to [−1, 1]."""

    def explore(ts: OffPolicyState, key: jax.Array):
        """Normalised exploratory actions [num_envs, act_dim] and the new OU state."""
        k_rand, k_noise = jax.random.split(key)
        greedy = learner.act(ts.learner, inputs(ts, ts.env_state.obs))
        sigma = noise_std(config, ts.steps, config.total_steps)
        if config.noise == "ou":
            noise_state, noise = ou_step(ts.noise, k_noise, sigma=sigma)
        else:
            noise_state = ts.noise
            noise = gaussian_noise(k_noise, greedy.shape, sigma)
        uniform = jax.random.uniform(k_rand, greedy.shape, minval=-1.0, maxval=1.0)
        action = jnp.where(ts.steps < config.learning_starts, uniform, jnp.clip(greedy + noise, -1.0, 1.0))
        return action, noise_state

    return explore


def _make_update(config: DDPGConfig, learner: Any, inputs: Any):
    """`update(ts, key) -> (ts, logs)`: one learner update on a replay batch, its observations
    seen through `inputs`."""

    def update(ts: OffPolicyState, key: jax.Array):
        """One learner update (critic; actor and targets every `policy_delay`) on a replay batch."""
        k_batch, k_target = jax.random.split(key)
        batch = replay_sample(ts.buffer, k_batch, config.batch_size)
        batch = batch.replace(obs=inputs(ts, batch.obs), next_obs=inputs(ts, batch.next_obs))
        ls, logs = learner.update(ts.learner, batch, k_target)
        return ts.replace(learner=ls), logs

    return update


# 63 lines: the closures share the networks, optimisers and env stack it builds; split, they would travel as arguments
def make_train(config: DDPGConfig, env: Env) -> Trainer:
    """Builds the DDPG/TD3 run of `config` on the bare `env` (wrapped here for training)."""
    if env.discrete_actions:
        raise ValueError(f"DDPG/TD3 need continuous actions; env {env.name!r} has discrete actions")
    stack = wrap(env, batch_size=config.num_envs)
    obs_dim, act_dim = env.observation_size, env.action_size
    learner = make_learner(config, obs_dim, act_dim)

    def inputs(ts: OffPolicyState, obs: jax.Array) -> jax.Array:
        """What the networks see of `obs` [..., obs_dim]: normalised with `normalise_obs`."""
        return normalise(ts.obs_stats, obs) if config.normalise_obs else obs

    def init(key: jax.Array) -> OffPolicyState:
        k_net, k_env, key = jax.random.split(key, 3)
        env_state = stack.reset(k_env)
        one = jax.tree.map(lambda x: x[0], transition(env_state, jnp.zeros((config.num_envs, act_dim)), env_state))
        return OffPolicyState(
            learner=learner.init(k_net), buffer=replay_init(one, config.buffer_size), env_state=env_state,
            noise=ou_init((config.num_envs, act_dim)), episodes=EpisodeStats.create(config.num_envs, env.episode_metrics),
            key=key, steps=jnp.zeros((), jnp.int32),
            obs_stats=stats_update(stats_init(obs_dim), env_state.obs) if config.normalise_obs else None,
        )

    explore, update = _make_explore(config, learner, inputs), _make_update(config, learner, inputs)

    def env_step(ts: OffPolicyState, _):
        key, k_act, k_update = jax.random.split(ts.key, 3)
        action, noise_state = explore(ts, k_act)
        next_state = stack.step(ts.env_state, to_env_action(env, action))
        buffer = replay_add(ts.buffer, transition(ts.env_state, action, next_state))
        ts = ts.replace(key=key, env_state=next_state, buffer=buffer,
                        noise=ou_reset(noise_state, next_state.done),
                        episodes=ts.episodes.update(next_state.reward, next_state.done, next_state.metrics),
                        steps=ts.steps + config.num_envs)
        if config.normalise_obs:
            ts = ts.replace(obs_stats=stats_update(ts.obs_stats, next_state.obs))

        def learn(ts):
            ts, logs = jax.lax.scan(update, ts, jax.random.split(k_update, config.updates_per_step))
            return ts, jax.tree.map(jnp.nanmean, logs)

        nan = jnp.float32(jnp.nan)
        return jax.lax.cond(seed_schedule(ts.steps >= config.learning_starts), learn,
                            lambda ts: (ts, {"critic_loss": nan, "actor_loss": nan, "q": nan}), ts)

    def chunk(ts: OffPolicyState):
        ts = ts.replace(episodes=ts.episodes.reset_totals())
        ts, logs = jax.lax.scan(env_step, ts, None, length=config.chunk_steps // config.num_envs)
        metrics = {k: jnp.nanmean(v) for k, v in logs.items()}
        metrics.update(ts.episodes.summary(), steps=ts.steps, updates=ts.updates)
        return ts, metrics

    num_chunks = -(-config.total_steps // config.chunk_steps)

    def train(key: jax.Array):
        ts, metrics = jax.lax.scan(lambda ts, _: chunk(ts), init(key), None, length=num_chunks)
        return ts, metrics

    def act(ts: OffPolicyState, obs: jax.Array) -> jax.Array:
        return to_env_action(env, learner.act(ts.learner, inputs(ts, obs)))

    return Trainer(init=init, chunk=chunk, train=train, act=act, num_chunks=num_chunks, networks=learner.networks,
                   heads=attack_heads(learner, lambda ts: ts.learner, inputs))
