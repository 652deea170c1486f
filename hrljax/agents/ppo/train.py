"""PPO (Schulman et al. 2017) trained end to end under `jit`, for continuous and discrete actions.

Shape of a run (purejaxrl's `make_train`): `make_train(config, env)` returns a
`Trainer` whose `init(key)` builds the whole `PPOState` and whose
`chunk(state)` advances it by `config.chunk_steps` env steps, i.e. one or more PPO
iterations, each three nested `lax.scan` stages:

1. rollout: `num_steps` vectorised steps of `num_envs` envs under the stochastic policy;
2. GAE (`hrljax.agents.common.gae.gae`): the value of every step's TRUE next observation
   (`info["final_obs"]`) bootstraps it unless it truly terminated, so time-limit ends
   bootstrap;
3. `update_epochs` epochs, each a fresh shuffle split into `num_minibatches` minibatches, of
   clipped-surrogate updates (`.losses`) through `clip_by_global_norm → adam` (`.update`,
   shared with the HPPO selector).

The host loop only moves between chunks; `train(key)` runs every chunk inside one jit, and
`jax.vmap(train)` trains several seeds at once. All randomness comes from the key given to
`init` / `train`, split at every use.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from hrljax.agents.common.acting import EpisodeStats, to_env_action
from hrljax.agents.common.checks import check_fields
from hrljax.agents.common.gae import gae
from hrljax.agents.common.normalise import RunningStats, stats_init, stats_update
from hrljax.agents.common.replay import transition
from hrljax.agents.common.trainer import Trainer
from hrljax.agents.ppo.losses import Batch
from hrljax.agents.ppo.networks import Networks, init_params, make_networks, mode, sample
from hrljax.agents.ppo.update import ppo_optimizer, ppo_update
from hrljax.attacks import Heads
from hrljax.envs.base import Env
from hrljax.envs.wrappers import wrap
from hrljax.validation import validate


@dataclasses.dataclass(frozen=True)
class PPOLearnerConfig:
    """One PPO learner's hyperparameters: everything of `PPOConfig` but the run's length and env
    batch (a hierarchy's PPO manager holds one; the hierarchy owns `num_envs`, `total_steps`
    and `chunk_steps`). Defaults from CleanRL's `ppo_continuous_action.py` (Huang et al. 2022,
    "The 37 implementation details of PPO"). For discrete actions CleanRL's `ppo.py` uses
    `ent_coef` 0.01."""

    num_steps: int = 128
    """Vectorised steps per rollout (a manager: decisions per env); an iteration collects
    `num_envs * num_steps` transitions."""
    lr: float = 3e-4
    """Adam learning rate (the initial one when annealed)."""
    anneal_lr: bool = True
    """Decay the learning rate linearly to 0 over the run's iterations (CleanRL `anneal_lr`)."""
    adam_eps: float = 1e-5
    """Adam epsilon (CleanRL and purejaxrl use 1e-5)."""
    gamma: float = 0.99
    """Discount factor."""
    gae_lambda: float = 0.95
    """GAE λ."""
    update_epochs: int = 10
    """Passes over each rollout."""
    num_minibatches: int = 32
    """Minibatches per pass; must divide `num_envs * num_steps`."""
    clip_eps: float = 0.2
    """Surrogate clip ε (also the value clip when `clip_value`)."""
    clip_value: bool = True
    """Clip the value update around the collection-time value (CleanRL `clip_vloss`; Brax does
    not). Slows value learning on large sparse rewards (see `max_grad_norm`)."""
    normalise_advantage: bool = True
    """Standardise advantages within each minibatch (CleanRL `norm_adv`)."""
    vf_coef: float = 0.5
    """Value-loss coefficient."""
    ent_coef: float = 0.0
    """Entropy-bonus coefficient (0 for continuous control; CleanRL's discrete `ppo.py` uses 0.01)."""
    max_grad_norm: float | None = 0.5
    """Global gradient-norm clip over actor and critic together (None: no clip, as Brax's PPO).
    Measured on PointMaze (`benchmarks/ppo_vs_brax/result.json`): with +100 goal rewards the value
    gradient dominates the joint norm, so a 0.5 clip all but stops the actor; either no clip or
    `clip_value=False` lets PPO solve it."""
    actor_hidden: tuple[int, ...] = (64, 64)
    """Actor hidden widths (tanh)."""
    critic_hidden: tuple[int, ...] = (64, 64)
    """Critic hidden widths (tanh)."""
    init_log_std: float = 0.0
    """Initial log-std of the Gaussian policy, in normalised action units (continuous only)."""
    normalise_obs: bool = True
    """Normalise observations with running statistics (CleanRL's `NormalizeObservation`)."""

    def __post_init__(self):
        validate(self)  # types, finiteness and each field's range (hrljax.validation)
        check_fields(
            self,
            positive=["num_steps", "lr", "adam_eps", "update_epochs", "num_minibatches", "clip_eps"],
            unit=["gamma", "gae_lambda"],
            nonnegative=["vf_coef", "ent_coef"],
        )
        if self.max_grad_norm is not None and not self.max_grad_norm > 0:
            raise ValueError(f"max_grad_norm must be > 0 or None, got {self.max_grad_norm!r}")
        for name in ["actor_hidden", "critic_hidden"]:
            widths = getattr(self, name)
            if not widths or any(int(w) < 1 for w in widths):
                raise ValueError(f"{name} must be non-empty positive widths, got {widths!r}")


@dataclasses.dataclass(frozen=True)
class PPOConfig(PPOLearnerConfig):
    """PPO hyperparameters: the learner's (`PPOLearnerConfig`) and the run's. CleanRL's 2048-step
    rollout of one env is spread over 16 envs × 128 steps (the same 2048 transitions per
    iteration) so the env batch vectorises."""

    num_envs: int = 16
    """Environments stepped in parallel."""
    total_steps: int = 1_000_000
    """Env steps to train for, summed over the parallel envs (CleanRL `total_timesteps`)."""
    chunk_steps: int = 20_480
    """Env steps per compiled chunk, a multiple of `num_envs * num_steps` (default: 10 iterations)."""

    def __post_init__(self):
        super().__post_init__()
        check_fields(self, positive=["num_envs", "total_steps", "chunk_steps"])
        if self.batch_size % self.num_minibatches:
            raise ValueError(f"num_minibatches ({self.num_minibatches}) must divide num_envs * num_steps "
                             f"({self.batch_size})")
        if self.chunk_steps % self.batch_size:
            raise ValueError(f"chunk_steps ({self.chunk_steps}) must be a multiple of num_envs * num_steps "
                             f"({self.batch_size})")

    @property
    def batch_size(self) -> int:
        """Transitions per iteration, `num_envs * num_steps`."""
        return self.num_envs * self.num_steps

    @property
    def minibatch_size(self) -> int:
        """Transitions per gradient update."""
        return self.batch_size // self.num_minibatches

    @property
    def iterations_per_chunk(self) -> int:
        """PPO iterations (rollout + update) per chunk."""
        return self.chunk_steps // self.batch_size


@struct.dataclass
class PPOState:
    """Everything a PPO run holds; checkpointing this pytree resumes the run exactly."""

    actor: Any
    """Actor parameters (with `log_std` for continuous actions)."""
    critic: Any
    """Critic parameters."""
    opt: Any
    """Optimiser (grad clip + Adam) state over `{"actor": actor, "critic": critic}`."""
    env_state: Any
    """Batched env State [num_envs]."""
    obs_stats: RunningStats
    """Running observation statistics [obs_dim] (left at the prior when `normalise_obs` is off)."""
    episodes: EpisodeStats
    """Running episode statistics for logging."""
    key: jax.Array
    """The run's PRNG key (split at every use; never reused)."""
    steps: jax.Array
    """int32 [] env steps taken so far (summed over envs)."""
    updates: jax.Array
    """int32 [] gradient (minibatch) updates so far."""


@struct.dataclass
class Step:
    """One vectorised rollout step; leaves [num_envs, ...] ([num_steps, num_envs, ...] stacked)."""

    obs: jax.Array
    """float32 [B, obs_dim] — network input (normalised) the action was taken from."""
    action: jax.Array
    """float32 [B, act_dim] unclipped sample, or int32 [B] index."""
    log_prob: jax.Array
    """float32 [B] — log π(action | obs)."""
    value: jax.Array
    """float32 [B] — V(obs)."""
    reward: jax.Array
    """float32 [B] — reward of the step."""
    done: jax.Array
    """float32 [B] — 1.0 where the episode ended for any reason."""
    terminal: jax.Array
    """float32 [B] — 1.0 where it truly terminated, `done * (1 - truncation)`."""
    next_value: jax.Array
    """float32 [B] — V of the true next observation (`info["final_obs"]`)."""


def value(nets: Networks, state: PPOState, obs: jax.Array) -> jax.Array:
    """The critic's V float32 [...] at raw observations `obs` [..., obs_dim] (normalised as in training)."""
    return nets.critic.apply(state.critic, nets.inputs(state.obs_stats, obs))


def _rollout_step(config: PPOConfig, env: Env, stack: Env, nets: Networks):
    """`env_step(ts, _) -> (ts, Step)`: one vectorised step under the stochastic policy; the
    observation statistics then take in the new observations."""

    def env_step(ts: PPOState, _):
        key, k_act = jax.random.split(ts.key)
        x = nets.inputs(ts.obs_stats, ts.env_state.obs)
        action, log_prob = sample(nets, ts.actor, x, k_act)
        env_action = action if nets.discrete else to_env_action(env, action)
        next_state = stack.step(ts.env_state, env_action)
        tr = transition(ts.env_state, action, next_state)
        stats = _observe(config, ts.obs_stats, next_state.obs)
        step = Step(obs=x, action=action, log_prob=log_prob, value=nets.critic.apply(ts.critic, x),
                    reward=tr.reward, done=next_state.done, terminal=tr.terminal,
                    next_value=nets.critic.apply(ts.critic, nets.inputs(stats, tr.next_obs)))
        ts = ts.replace(key=key, env_state=next_state, obs_stats=stats,
                        episodes=ts.episodes.update(next_state.reward, next_state.done, next_state.metrics),
                        steps=ts.steps + config.num_envs)
        return ts, step

    return env_step


def _observe(config: PPOConfig, stats: RunningStats, obs: jax.Array) -> RunningStats:
    return stats_update(stats, obs) if config.normalise_obs else stats


def _epoch_keys(key: jax.Array, epochs: int) -> tuple[jax.Array, jax.Array]:
    """`(key after, [epochs, 2] shuffle keys)`: `key, k = split(key)` once per epoch, in order."""

    def split(key, _):
        key, k_perm = jax.random.split(key)
        return key, k_perm

    return jax.lax.scan(split, key, None, length=epochs)


def make_train(config: PPOConfig, env: Env) -> Trainer:
    """Builds the PPO run of `config` on the bare `env` (wrapped here for training)."""
    stack = wrap(env, batch_size=config.num_envs)
    obs_dim = env.observation_size
    nets = make_networks(env.action_size, env.discrete_actions, config.actor_hidden, config.critic_hidden,
                         config.init_log_std, config.normalise_obs)
    num_chunks = -(-config.total_steps // config.chunk_steps)
    tx = ppo_optimizer(config, num_chunks * config.iterations_per_chunk)
    env_step = _rollout_step(config, env, stack, nets)

    def init(key: jax.Array) -> PPOState:
        k_net, k_env, key = jax.random.split(key, 3)
        actor, critic = init_params(nets, k_net, obs_dim)
        env_state = stack.reset(k_env)
        return PPOState(
            actor=actor, critic=critic, opt=tx.init({"actor": actor, "critic": critic}),
            env_state=env_state, obs_stats=_observe(config, stats_init(obs_dim), env_state.obs),
            episodes=EpisodeStats.create(config.num_envs, env.episode_metrics), key=key,
            steps=jnp.zeros((), jnp.int32), updates=jnp.zeros((), jnp.int32),
        )

    def iteration(ts: PPOState, _):
        """Rollout → GAE → `update_epochs` epochs (`ppo_update`); logs averaged over the minibatch updates."""
        ts, steps = jax.lax.scan(env_step, ts, None, length=config.num_steps)
        advantage, target = gae(steps.reward, steps.value, steps.next_value, steps.terminal, steps.done,
                                config.gamma, config.gae_lambda)
        batch = Batch(obs=steps.obs, action=steps.action, log_prob=steps.log_prob, value=steps.value,
                      advantage=advantage, target=target)
        batch = jax.tree.map(lambda x: jnp.reshape(x, (config.batch_size,) + x.shape[2:]), batch)
        key, keys = _epoch_keys(ts.key, config.update_epochs)
        params, opt, logs = ppo_update({"actor": ts.actor, "critic": ts.critic}, ts.opt, batch, keys, nets, tx,
                                       config)
        ts = ts.replace(actor=params["actor"], critic=params["critic"], opt=opt, key=key,
                        updates=ts.updates + config.update_epochs * config.num_minibatches)
        return ts, jax.tree.map(jnp.mean, logs)

    def chunk(ts: PPOState):
        ts = ts.replace(episodes=ts.episodes.reset_totals())
        ts, logs = jax.lax.scan(iteration, ts, None, length=config.iterations_per_chunk)
        metrics = {k: jnp.mean(v) for k, v in logs.items()}
        metrics.update(ts.episodes.summary(), steps=ts.steps)
        return ts, metrics

    def train(key: jax.Array):
        return jax.lax.scan(lambda ts, _: chunk(ts), init(key), None, length=num_chunks)

    return Trainer(init=init, chunk=chunk, train=train, act=lambda ts, obs: _act(nets, env, ts, obs),
                   num_chunks=num_chunks, networks=nets, heads=_heads(nets))


def _act(nets: Networks, env: Env, ts: PPOState, obs: jax.Array) -> jax.Array:
    """The greedy env action of raw observations `obs` [..., obs_dim]."""
    action = mode(nets, ts.actor, nets.inputs(ts.obs_stats, obs))
    return action if nets.discrete else to_env_action(env, action)


def _heads(nets: Networks) -> Heads:
    """The policy's logits [..., num_actions] (discrete) or unclipped mean [..., act_dim]; continuous
    PPO has no action-value critic, so only the targeted attack applies to it."""

    def output(ts: PPOState, obs: jax.Array) -> jax.Array:
        out = nets.actor.apply(ts.actor, nets.inputs(ts.obs_stats, obs))
        return out if nets.discrete else out[0]

    return Heads(output=output, discrete=nets.discrete)
