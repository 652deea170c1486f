"""HIRO's goal algebra (Nachum et al. 2018; docs/studies/hrl.md): relative goals, their transition, the
worker's intrinsic reward, and the manager's off-policy goal relabelling.

Goals live on `dims` of the observation; `s[dims] + g` is the state the worker aims for.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from hrljax.envs.base import Bounds


def goal_transition(obs: jax.Array, goal: jax.Array, next_obs: jax.Array, dims: tuple[int, ...]) -> jax.Array:
    """`h(s, g, s') = s + g − s'` on `dims`: the same absolute target, relative to `s'`.

    `obs`, `next_obs` float32 [..., obs_dim]; `goal` float32 [..., len(dims)].
    """
    d = np.asarray(dims)
    return obs[..., d] + goal - next_obs[..., d]


def intrinsic_reward(obs: jax.Array, goal: jax.Array, next_obs: jax.Array, dims: tuple[int, ...]) -> jax.Array:
    """The worker's reward float32 [...]: `−‖s + g − s'‖₂` on `dims`."""
    return -jnp.linalg.norm(goal_transition(obs, goal, next_obs, dims), axis=-1)


def to_goal(action: jax.Array, bounds: Bounds) -> jax.Array:
    """A normalised manager action in [−1, 1] → a goal in `bounds` (`tanh·max + offset`)."""
    return bounds.low + (jnp.clip(action, -1.0, 1.0) + 1.0) * 0.5 * bounds.range


def from_goal(goal: jax.Array, bounds: Bounds) -> jax.Array:
    """The inverse of `to_goal` (goals outside `bounds` map outside [−1, 1])."""
    return (goal - bounds.low) / (0.5 * bounds.range) - 1.0


def candidate_goals(goal: jax.Array, achieved: jax.Array, bounds: Bounds, key: jax.Array,
                    num_samples: int = 8, std_fraction: float = 0.5) -> jax.Array:
    """HIRO's relabelling candidates float32 [..., 2 + num_samples, goal_size] (docs/studies/hrl.md).

    The stored `goal`, the `achieved` delta `s_{t+c} − s_t` and `num_samples` draws
    from `N(achieved, (std_fraction · range)²)`, every one clipped to `bounds`.
    """
    noise = jax.random.normal(key, achieved.shape[:-1] + (num_samples, achieved.shape[-1]))
    samples = achieved[..., None, :] + noise * (std_fraction * bounds.range)
    cands = jnp.concatenate([goal[..., None, :], achieved[..., None, :], samples], axis=-2)
    return jnp.clip(cands, bounds.low, bounds.high)


def correction_scores(candidates: jax.Array, worker_obs: jax.Array, worker_action: jax.Array,
                      mask: jax.Array, policy: Callable[[jax.Array, jax.Array], jax.Array],
                      dims: tuple[int, ...]) -> jax.Array:
    """Log-likelihood proxy float32 [..., K] of each candidate goal under the current worker.

    Each candidate `g̃` is rolled through `h` over the segment —
    `g̃_i = s_0 + g̃ − s_i` on `dims` — and scored `−Σ_i mask_i ‖a_i − μ(s_i, g̃_i)‖²`
    (actions normalised to [−1, 1], so the half action range is 1).

    Args:
      candidates: float32 [..., K, goal_size].
      worker_obs: float32 [..., c, obs_dim], the observations `s_0 … s_{c−1}`.
      worker_action: float32 [..., c, act_dim], the stored actions.
      mask: float32 [..., c], 1 for the steps of the segment.
      policy: the worker's `μ(obs, goal) -> action`, broadcasting over leading axes.
      dims: goal dimensions of the observation.
    """
    d = np.asarray(dims)
    start = worker_obs[..., :1, d]                                        # [..., 1, g]
    rolled = (start[..., None, :, :] + candidates[..., :, None, :]
              - worker_obs[..., None, :, d])                              # [..., K, c, g]
    obs = jnp.broadcast_to(worker_obs[..., None, :, :], rolled.shape[:-1] + worker_obs.shape[-1:])
    predicted = policy(obs, rolled)                                       # [..., K, c, act]
    err = jnp.sum((worker_action[..., None, :, :] - predicted) ** 2, axis=-1)
    return -jnp.sum(err * mask[..., None, :], axis=-1)


def relabel(goal: jax.Array, worker_obs: jax.Array, worker_action: jax.Array, mask: jax.Array,
            next_obs: jax.Array, policy: Callable[[jax.Array, jax.Array], jax.Array], bounds: Bounds,
            dims: tuple[int, ...], key: jax.Array, num_samples: int = 8) -> jax.Array:
    """The best-scoring of `candidate_goals` float32 [..., goal_size] (off-policy correction).

    `next_obs` [..., obs_dim] is the segment's end state, giving the achieved delta.
    """
    d = np.asarray(dims)
    achieved = next_obs[..., d] - worker_obs[..., 0, d]
    cands = candidate_goals(goal, achieved, bounds, key, num_samples)
    scores = correction_scores(cands, worker_obs, worker_action, mask, policy, dims)
    best = jnp.argmax(scores, axis=-1)
    return jnp.take_along_axis(cands, best[..., None, None], axis=-2)[..., 0, :]
