"""MLP building blocks (flax linen).

Actions are normalised: actors output `a ∈ [−1, 1]^act_dim` (tanh), and agents map them to the
env's declared action box (`hrljax.envs.base.to_env_action`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp


class MLP(nn.Module):
    """Fully connected torso: `Dense → activation` per hidden width, then `Dense(out)`."""

    hidden: Sequence[int]
    """Widths of the hidden layers, e.g. `(256, 256)`."""
    out: int
    """Output width."""
    activation: Callable[[jax.Array], jax.Array] = nn.relu
    """Hidden-layer nonlinearity."""
    out_scale: float = 1.0
    """Scale of the last layer's (variance-scaling) initialisation; small values start near 0."""

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        """`x` float32 [..., in] → float32 [..., out]."""
        for width in self.hidden:
            x = self.activation(nn.Dense(width)(x))
        init = nn.initializers.variance_scaling(self.out_scale, "fan_avg", "uniform")
        return nn.Dense(self.out, kernel_init=init)(x)


class Actor(nn.Module):
    """Deterministic policy `μ(s) = tanh(MLP(s))` ∈ [−1, 1]^act_dim."""

    action_dim: int
    """Action dimensions."""
    hidden: Sequence[int] = (256, 256)
    """Hidden widths."""

    @nn.compact
    def __call__(self, obs: jax.Array, pre_tanh: bool = False) -> jax.Array:
        """`obs` float32 [..., obs_dim] → action float32 [..., action_dim] in [−1, 1] (or, with
        `pre_tanh`, the MLP's output before the tanh)."""
        x = MLP(self.hidden, self.action_dim)(obs)
        return x if pre_tanh else jnp.tanh(x)


class Critic(nn.Module):
    """State–action value `Q(s, a) = MLP([s, a])`."""

    hidden: Sequence[int] = (256, 256)
    """Hidden widths."""

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array) -> jax.Array:
        """`obs` [..., obs_dim], `action` [..., act_dim] → Q float32 [...]."""
        return MLP(self.hidden, 1)(jnp.concatenate([obs, action], axis=-1))[..., 0]


class TwinCritic(nn.Module):
    """Two independent critics (TD3's clipped double Q); returns both."""

    hidden: Sequence[int] = (256, 256)
    """Hidden widths of each critic."""

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array) -> jax.Array:
        """→ Q float32 [2, ...]: row 0 is the critic the actor climbs."""
        return jnp.stack([Critic(self.hidden, name=f"q{i}")(obs, action) for i in range(2)])


class DiscreteQ(nn.Module):
    """Action values for `n` discrete actions: `Q(s, ·) = MLP(s)`."""

    num_actions: int
    """Number of discrete actions."""
    hidden: Sequence[int] = (256, 256)
    """Hidden widths."""

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        """`obs` [..., obs_dim] → Q float32 [..., num_actions]."""
        return MLP(self.hidden, self.num_actions)(obs)
