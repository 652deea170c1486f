"""Exploration noise: i.i.d. Gaussian and Ornstein–Uhlenbeck (DDPG's temporally correlated noise).

OU noise is a pytree (`OUState`) carried in the rollout state: `ou_init` once,
`ou_step` every control step, `ou_reset` on episode ends.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
from flax import struct


def gaussian_noise(key: jax.Array, shape: Sequence[int], sigma: float | jax.Array) -> jax.Array:
    """float32 `shape` samples of N(0, sigma²); `sigma` (action units) may be an array
    broadcastable to `shape` (e.g. per-dimension [act_dim]) and may be traced."""
    return jnp.asarray(sigma, jnp.float32) * jax.random.normal(key, tuple(shape), jnp.float32)


@struct.dataclass
class OUState:
    """Ornstein–Uhlenbeck process state.

    Attributes:
      x: float32 [..., act_dim] — current noise value (action units).
    """

    x: jax.Array


def ou_init(shape: Sequence[int]) -> OUState:
    """The process at rest: `x` zeros float32 `shape` (e.g. [B, act_dim])."""
    return OUState(x=jnp.zeros(tuple(shape), jnp.float32))


def ou_step(
    state: OUState,
    key: jax.Array,
    theta: float | jax.Array = 0.15,
    sigma: float | jax.Array = 0.2,
    dt: float | jax.Array = 1e-2,
    mu: float | jax.Array = 0.0,
) -> tuple[OUState, jax.Array]:
    """One Euler–Maruyama step `x' = x + theta (mu - x) dt + sigma sqrt(dt) N(0, 1)`.

    Args:
      state: current process, x float32 [..., act_dim].
      key: PRNG key (the same key gives the same step).
      theta: mean-reversion rate [1/time], > 0 for a stationary process.
      sigma: diffusion scale [action units / sqrt(time)]; stationary std is
        about `sigma / sqrt(2 theta)`.
      dt: time step [time].
      mu: long-run mean [action units].

    Returns:
      `(new_state, noise)` with noise = new_state.x, float32 [..., act_dim].
    """
    x = state.x
    eps = jax.random.normal(key, x.shape, jnp.float32)
    x = x + theta * (mu - x) * dt + sigma * jnp.sqrt(dt) * eps
    return OUState(x=x), x


def ou_reset(state: OUState, done: jax.Array) -> OUState:
    """Zeroes `x` in the rows whose episode ended.

    Args:
      state: process, x float32 [..., act_dim].
      done: float32 [...] (x's leading axes), 1.0 where the episode ended; broadcast over act_dim.

    Returns:
      The process with `x[i] = 0` wherever `done[i] > 0`, unchanged elsewhere.
    """
    ended = jnp.asarray(done)[..., None] > 0
    return OUState(x=jnp.where(ended, 0.0, state.x))
