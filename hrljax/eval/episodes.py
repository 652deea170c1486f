"""Whole-episode metrics of a policy: return, length and the sum of every env metric.

:func:`evaluate` in :mod:`hrljax.agents.common.acting` reports returns and success; task
comparisons (the orchard's apples picked, collisions, travel) need the env's own per-step
metrics summed over each episode. :func:`episode_metrics` runs ``n`` episodes in one jitted,
vmapped ``lax.scan`` of the env's full time limit, masking steps after each episode's end.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

from hrljax.envs.base import Env


def episode_metrics(env: Env, policy: Callable[[jax.Array, jax.Array], jax.Array], key: jax.Array, n: int,
                    record: Callable | None = None, params=None, on_state: bool = False) -> dict:
    """``n`` episodes of ``policy(obs [obs_dim], key) -> action`` on the bare ``env``.

    With ``on_state`` the policy gets the whole :class:`~hrljax.envs.base.State` instead of its
    ``obs`` (a rule-based controller reading the env's sensed ``info``, e.g. the Panda's hybrid).
    ``params``: the env's sweepable parameters for every episode (default: its defaults).

    Returns a dict of float32 [n]: ``return``, ``length`` [steps] and, for every key of the env's
    ``metrics``, its sum over the episode. With ``record(state) -> pytree`` the dict also holds
    ``"trace"``: that pytree per step, [n, episode_length, ...] (for rendering).
    """
    T = env.episode_length

    def one(k):
        k_reset, k_act = jax.random.split(k)
        state = env.reset(k_reset, params)

        def body(carry, t):
            state, alive, sums = carry
            action = policy(state if on_state else state.obs, jax.random.fold_in(k_act, t))
            nxt = env.step(state, action)
            step = {"return": nxt.reward, "length": jnp.ones(()), **nxt.metrics}
            sums = {name: sums[name] + alive * v for name, v in step.items()}
            alive = alive * (1.0 - nxt.done)
            out = record(nxt) if record is not None else None
            state = jax.tree.map(lambda a, b: jnp.where(alive > 0, a, b), nxt, state)
            return (state, alive, sums), out

        zero = {"return": jnp.zeros(()), "length": jnp.zeros(()), **{k: jnp.zeros(()) for k in state.metrics}}
        (_, _, sums), trace = jax.lax.scan(body, (state, jnp.ones(()), zero), jnp.arange(T))
        if record is not None:
            sums["trace"] = trace
        return sums

    return jax.vmap(one)(jax.random.split(key, n))
