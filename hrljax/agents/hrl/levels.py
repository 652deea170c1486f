"""What both levels of a HIRO hierarchy share: their views of the observation, the Gaussian
exploration schedule, a uniform goal, and repeated updates.

Shapes: `obs [..., env obs_dim]`; a view is `obs[..., index]` (`Env.hierarchy`'s
`manager_obs` / `worker_obs`, None: all of it).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from hrljax.agents.common.acting import linear_epsilon
from hrljax.envs.base import Env, Hierarchy


def view(obs: jax.Array, index: tuple[int, ...] | None) -> jax.Array:
    """`obs[..., index]` (all of `obs` when `index` is None)."""
    return obs if index is None else obs[..., np.asarray(index)]


def net_input(env: Env, index: tuple[int, ...] | None, scaled: bool) -> Callable[[jax.Array], jax.Array]:
    """`obs [..., env obs_dim] -> [..., n]`: what a level's networks see of the observation —
    its view (`index`), mapped from the env's declared box to [−1, 1] when `scaled`
    (`HIROConfig.scale_inputs`). ValueError names the env when its box is not finite."""
    if not scaled:
        return lambda obs: view(obs, index)
    b = env.observation_bounds
    low, high = np.asarray(b.low, np.float64), np.asarray(b.high, np.float64)
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high > low)):
        raise ValueError(f"scale_inputs needs a finite observation box with high > low; env {env.name!r} "
                         f"declares low={low.tolist()} high={high.tolist()}")
    mid = view(jnp.asarray((low + high) / 2, jnp.float32), index)
    half = view(jnp.asarray((high - low) / 2, jnp.float32), index)
    return lambda obs: (view(obs, index) - mid) / half


def exploration_std(level: Any, steps: jax.Array, total_steps: int) -> jax.Array:
    """float32 [] — the Gaussian exploration std of a level (a `TD3LearnerConfig`) after `steps`
    env steps: `exploration_noise`, falling linearly to `exploration_noise_final` over the
    `exploration_decay_steps` after its `learning_starts` (None: up to `total_steps`);
    constant when `exploration_noise_final` is None."""
    if level.exploration_noise_final is None:
        return jnp.float32(level.exploration_noise)
    decay = (total_steps - level.learning_starts if level.exploration_decay_steps is None
             else level.exploration_decay_steps)
    return linear_epsilon(jnp.maximum(steps - level.learning_starts, 0), level.exploration_noise,
                          level.exploration_noise_final, decay)


def uniform_goal(key: jax.Array, batch: int, hier: Hierarchy) -> jax.Array:
    """float32 [batch, goal_size] uniform in the goal space's box."""
    b = hier.goal_bounds
    return jax.random.uniform(key, (batch, hier.goal_size), minval=b.low, maxval=b.high)


def repeat(update, state, key: jax.Array, n: int):
    """`n` successive `update(state, key_i)` (a scan); logs averaged over them."""
    state, logs = jax.lax.scan(update, state, jax.random.split(key, n))
    return state, jax.tree.map(jnp.nanmean, logs)


def check_td3_level(owner: str, name: str, level: Any) -> None:
    """ValueError naming `owner.name` when a TD3 level asks for what HIRO's levels do not do:
    OU noise or running observation normalisation (`HIROConfig.scale_inputs` maps a level's
    inputs instead)."""
    if level.noise != "gaussian":
        raise ValueError(f"{owner}.{name}.noise={level.noise!r}: HIRO's levels explore with Gaussian noise; "
                         "expected 'gaussian'")
    if level.normalise_obs:
        raise ValueError(f"{owner}.{name}.normalise_obs=True: HIRO's levels do not normalise observations; "
                         "set scale_inputs to map them to [-1, 1]")
