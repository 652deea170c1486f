"""PPO networks and their action distributions: separate actor and critic MLPs
(`hrljax.networks.MLP`, tanh as in CleanRL and purejaxrl).

* continuous: a diagonal Gaussian `N(μ(s), exp(log_std)²)` with a state-independent
  `log_std` parameter [act_dim]; samples are unbounded (the log-prob is of the raw sample) and
  clipped to [−1, 1] only when sent to the env;
* discrete: a categorical over `num_actions` logits; actions are int32 indices.

Observations reaching these functions are already normalised (see `Networks.inputs`).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp

from hrljax.agents.common.normalise import RunningStats, normalise
from hrljax.networks import MLP

_LOG_2PI = math.log(2.0 * math.pi)


class GaussianActor(nn.Module):
    """`obs [..., obs_dim] → (mean [..., act_dim], log_std [act_dim])`."""

    action_dim: int
    """Action dimensions."""
    hidden: tuple[int, ...] = (64, 64)
    """Hidden widths."""
    init_log_std: float = 0.0
    """Initial log standard deviation (0: std 1 in normalised action units, as CleanRL)."""

    @nn.compact
    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        mean = MLP(self.hidden, self.action_dim, activation=nn.tanh, out_scale=0.01)(obs)
        log_std = self.param("log_std", nn.initializers.constant(self.init_log_std), (self.action_dim,))
        return mean, log_std


class CategoricalActor(nn.Module):
    """`obs [..., obs_dim] → logits [..., num_actions]`."""

    num_actions: int
    """Number of discrete actions."""
    hidden: tuple[int, ...] = (64, 64)
    """Hidden widths."""

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        return MLP(self.hidden, self.num_actions, activation=nn.tanh, out_scale=0.01)(obs)


class ValueCritic(nn.Module):
    """State value `V(s) = MLP(s)`: `obs [..., obs_dim] → float32 [...]`."""

    hidden: tuple[int, ...] = (64, 64)
    """Hidden widths."""

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        return MLP(self.hidden, 1, activation=nn.tanh)(obs)[..., 0]


class Networks(NamedTuple):
    """The PPO modules and the static facts needed to use them."""

    actor: nn.Module
    """`GaussianActor` (continuous) or `CategoricalActor` (discrete)."""
    critic: nn.Module
    """`ValueCritic`."""
    discrete: bool
    """True for a categorical policy over int32 action indices."""
    normalise_obs: bool
    """True when observations pass through the run's `RunningStats` first."""

    def inputs(self, stats: RunningStats, obs: jax.Array) -> jax.Array:
        """The network input for raw `obs` [..., obs_dim]: normalised by `stats` if enabled."""
        obs = jnp.asarray(obs, jnp.float32)
        return normalise(stats, obs) if self.normalise_obs else obs


def make_networks(action_size: int, discrete: bool, actor_hidden: tuple[int, ...],
                  critic_hidden: tuple[int, ...], init_log_std: float, normalise_obs: bool) -> Networks:
    """Builds the actor (Gaussian or categorical over `action_size` choices) and the critic."""
    actor = (CategoricalActor(action_size, actor_hidden) if discrete
             else GaussianActor(action_size, actor_hidden, init_log_std))
    return Networks(actor, ValueCritic(critic_hidden), discrete, normalise_obs)


def init_params(nets: Networks, key: jax.Array, obs_dim: int) -> tuple[Any, Any]:
    """`(actor_params, critic_params)` for one seed."""
    k_actor, k_critic = jax.random.split(key)
    obs = jnp.zeros((1, obs_dim))
    return nets.actor.init(k_actor, obs), nets.critic.init(k_critic, obs)


def sample(nets: Networks, params: Any, obs: jax.Array, key: jax.Array) -> tuple[jax.Array, jax.Array]:
    """A stochastic action and its log-probability.

    Returns `(action, log_prob)`: action float32 [..., act_dim] unbounded (continuous) or int32
    [...] (discrete); log_prob float32 [...].
    """
    if nets.discrete:
        logits = nets.actor.apply(params, obs)
        action = jax.random.categorical(key, logits).astype(jnp.int32)
    else:
        mean, log_std = nets.actor.apply(params, obs)
        action = mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape)
    return action, log_prob_entropy(nets, params, obs, action)[0]


def log_prob_entropy(nets: Networks, params: Any, obs: jax.Array, action: jax.Array):
    """`(log π(action | obs), entropy of π(· | obs))`, both float32 [...]."""
    if nets.discrete:
        logp = jax.nn.log_softmax(nets.actor.apply(params, obs))
        chosen = jnp.take_along_axis(logp, action[..., None].astype(jnp.int32), axis=-1)[..., 0]
        return chosen, -jnp.sum(jnp.exp(logp) * logp, axis=-1)
    mean, log_std = nets.actor.apply(params, obs)
    z = (action - mean) * jnp.exp(-log_std)
    logp = jnp.sum(-0.5 * jnp.square(z) - log_std - 0.5 * _LOG_2PI, axis=-1)
    entropy = jnp.sum(log_std + 0.5 * (1.0 + _LOG_2PI)) * jnp.ones(mean.shape[:-1])
    return logp, entropy


def mode(nets: Networks, params: Any, obs: jax.Array) -> jax.Array:
    """The deterministic action: argmax int32 [...] (discrete) or the mean clipped to [−1, 1]."""
    if nets.discrete:
        return jnp.argmax(nets.actor.apply(params, obs), axis=-1).astype(jnp.int32)
    return jnp.clip(nets.actor.apply(params, obs)[0], -1.0, 1.0)
