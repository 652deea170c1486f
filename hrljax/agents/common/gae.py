"""Generalised advantage estimation (Schulman et al. 2016) as one reverse `lax.scan`.

Time-major throughout: every array is [T, B] (T rollout steps, B parallel envs). Two signals
keep truncation honest:

* `terminals` (true terminations) cut the bootstrap in the TD error, and `next_values` is
  the value of the TRUE next observation (`info["final_obs"]`), so a time-limit end
  bootstraps from its real last state;
* `dones` (any episode end) stop the advantage recursion, so no credit flows across episodes.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def gae(
    rewards: jax.Array,
    values: jax.Array,
    next_values: jax.Array,
    terminals: jax.Array,
    dones: jax.Array,
    gamma: float | jax.Array,
    lam: float | jax.Array,
) -> tuple[jax.Array, jax.Array]:
    """Advantages and value targets of a rollout.

    `delta_t = r_t + gamma * (1 - terminal_t) * next_values_t - values_t` and
    `A_t = delta_t + gamma * lam * (1 - done_t) * A_{t+1}` with `A_T = 0`.

    Args:
      rewards: float32 [T, B] — reward of step t.
      values: float32 [T, B] — V(obs_t).
      next_values: float32 [T, B] — V of the true next observation of step t.
      terminals: float32 [T, B] — 1.0 where step t truly terminated (`done * (1 - truncation)`).
      dones: float32 [T, B] — 1.0 where an episode ended at step t for any reason.
      gamma: discount per step, in [0, 1] (may be a traced scalar, so sweeps can vmap over it).
      lam: GAE lambda, in [0, 1] (may be traced).

    Returns:
      `(advantages, returns)`, both float32 [T, B]; `returns = advantages + values`.
    """
    deltas = rewards + gamma * (1.0 - terminals) * next_values - values
    decay = gamma * lam * (1.0 - dones)

    def step(next_advantage: jax.Array, inputs: tuple[jax.Array, jax.Array]):
        delta, discount = inputs
        advantage = delta + discount * next_advantage
        return advantage, advantage

    _, advantages = jax.lax.scan(step, jnp.zeros_like(deltas[0]), (deltas, decay), reverse=True)
    return advantages, advantages + values
