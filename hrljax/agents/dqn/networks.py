"""DQN's network: one `DiscreteQ` (the target network shares the module,
with its own parameters)."""

from __future__ import annotations

from typing import NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp

from hrljax.networks import DiscreteQ


class Networks(NamedTuple):
    """The Q module: `q.apply(params, obs [..., obs_dim]) -> Q float32 [..., num_actions]`."""

    q: nn.Module
    num_actions: int


def make_networks(num_actions: int, hidden: tuple[int, ...]) -> Networks:
    """Builds the Q network for `num_actions` discrete actions."""
    return Networks(DiscreteQ(num_actions, hidden), num_actions)


def init_params(nets: Networks, key: jax.Array, obs_dim: int):
    """Q-network parameters for one seed."""
    return nets.q.init(key, jnp.zeros((1, obs_dim)))
