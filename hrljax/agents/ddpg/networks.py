"""DDPG/TD3 networks: a tanh actor and a single or twin Q critic (`hrljax.networks`)."""

from __future__ import annotations

from typing import NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp

from hrljax.networks import Actor, Critic, TwinCritic


class Networks(NamedTuple):
    """The two modules; critics return Q float32 [n_critics, ...] (n_critics = 1 or 2)."""

    actor: nn.Module
    critic: nn.Module
    n_critics: int


class _SingleCritic(nn.Module):
    """A `Critic` with a leading critic axis of size 1."""

    hidden: tuple[int, ...]

    @nn.compact
    def __call__(self, obs, action):
        return Critic(self.hidden, name="q0")(obs, action)[None]


def make_networks(action_dim: int, actor_hidden: tuple[int, ...], critic_hidden: tuple[int, ...],
                  twin: bool) -> Networks:
    """Builds the actor and the critic (twin for TD3)."""
    critic = TwinCritic(critic_hidden) if twin else _SingleCritic(critic_hidden)
    return Networks(Actor(action_dim, actor_hidden), critic, 2 if twin else 1)


def init_params(nets: Networks, key: jax.Array, obs_dim: int, action_dim: int):
    """`(actor_params, critic_params)` for one seed."""
    k_actor, k_critic = jax.random.split(key)
    obs, act = jnp.zeros((1, obs_dim)), jnp.zeros((1, action_dim))
    return nets.actor.init(k_actor, obs), nets.critic.init(k_critic, obs, act)
