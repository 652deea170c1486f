"""Whole-episode metrics of a policy: return, length and the sum of every env metric.

`evaluate` in `hrljax.agents.common.acting` reports returns and success; task
comparisons (the orchard's apples picked, collisions, travel) need the env's own per-step
metrics summed over each episode. `episode_metrics` runs `n` episodes of one policy, and
`seeds_episode_metrics` `n` episodes of each of a stack of trained seeds, in one jitted
`lax.scan` over the env's full time limit, masking steps after each episode's end.

A policy is a function of the observation (and a key), or a `WithMemory`
(`hrljax.agents.common.acting`) that carries a
memory from step to step of an episode: a hierarchy's current goal and the steps since its
manager's last decision (`hrljax.agents.hrl.rollout.greedy_policy`).

The scan is outermost and the episodes (and seeds) are vmapped inside its body, never the other
way round: `vmap` of a `scan` re-batches the scan body until its carry's batching settles
(twice per vmapped axis). Measured on HDDPG's orchard evaluation (5 seeds × 20 episodes, 2 cores),
with the same sums: lowering 55 s → 22 s, compiling 34 s → 25 s.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from hrljax.agents.common.acting import WithMemory
from hrljax.envs.base import Env


def _over(fn: Callable, depth: int, in_axes=0) -> Callable:
    """`fn` vmapped over `depth` leading axes."""
    for _ in range(depth):
        fn = jax.vmap(fn, in_axes=in_axes)
    return fn


def _rollout(env: Env, act: Callable, keys: jax.Array, params, record: Callable | None, on_state: bool,
             memory: Any = None, begin: Callable | None = None) -> dict:
    """Episodes for the keys `keys` [*lead, 2]: `act(obs or state [*lead, ...], keys [*lead, 2])
    -> actions [*lead, action_size]`, or with a `memory` (one episode's, unbatched)
    `act(obs or state, keys, memory [*lead, ...]) -> (actions, memory)`; with `begin` the memory
    starts as `begin(first obs or state)` per episode. Returns the sums of `episode_metrics`,
    [*lead]."""
    depth = keys.ndim - 1
    T = env.episode_length
    split = _over(jax.random.split, depth)(keys)
    k_reset, k_act = split[..., 0, :], split[..., 1, :]
    state = _over(lambda k: env.reset(k, params), depth)(k_reset)
    step = _over(env.step, depth)
    fold = _over(jax.random.fold_in, depth, in_axes=(0, None))
    record = _over(record, depth) if record is not None else None
    lead = keys.shape[:-1]
    if begin is not None:
        memory = _over(begin, depth)(state if on_state else state.obs)
    elif memory is not None:
        memory = jax.tree.map(lambda x: jnp.broadcast_to(jnp.asarray(x), lead + jnp.shape(x)), memory)

    def body(carry, t):
        state, alive, sums, mem = carry
        seen = state if on_state else state.obs
        if mem is None:
            action = act(seen, fold(k_act, t))
        else:
            action, mem = act(seen, fold(k_act, t), mem)
        nxt = step(state, action)
        per_step = {"return": nxt.reward, "length": jnp.ones(lead), **nxt.metrics}
        sums = {name: sums[name] + alive * v for name, v in per_step.items()}
        alive = alive * (1.0 - nxt.done)
        out = record(state, action, nxt) if record is not None else None

        def keep(a, b):  # a finished episode keeps its last state
            mask = (alive > 0).reshape(lead + (1,) * (a.ndim - len(lead)))
            return jnp.where(mask, a, b)

        return (jax.tree.map(keep, nxt, state), alive, sums, mem), out

    zero = {name: jnp.zeros(lead) for name in ("return", "length", *state.metrics)}
    (_, _, sums, _), trace = jax.lax.scan(body, (state, jnp.ones(lead), zero, memory), jnp.arange(T))
    if record is not None:  # [T, *lead, ...] -> [*lead, T, ...]
        sums["trace"] = jax.tree.map(lambda x: jnp.moveaxis(x, 0, depth), trace)
    return sums


def episode_metrics(env: Env, policy: Callable[[jax.Array, jax.Array], jax.Array] | WithMemory, key: jax.Array,
                    n: int, record: Callable | None = None, params=None, on_state: bool = False,
                    keys: jax.Array | None = None) -> dict:
    """`n` episodes of `policy(obs [obs_dim], key) -> action` (or a `WithMemory`) on
    the bare `env`.

    With `on_state` the policy gets the whole `State` instead of its
    `obs` (a rule-based controller reading the env's sensed `info`, e.g. the Panda's hybrid).
    `params`: the env's sweepable parameters for every episode (default: its defaults).
    Episode i resets with, and draws its action keys from, `split(key, n)[i]`, or `keys[i]`
    when `keys` [n, 2] is given (chosen episodes, e.g. start–goal pairs filtered beforehand).

    Returns a dict of float32 [n]: `return`, `length` [steps] and, for every key of the env's
    `metrics`, its sum over the episode. With `record(state, action, next_state) -> pytree`
    (one episode's transition, unbatched) the dict also holds `"trace"`: that pytree per step,
    [n, episode_length, ...] (for rendering and per-step analyses). The trace runs the whole time
    limit: steps after an episode's end step on from its last state, so mask them with the
    recorded `done`.
    """
    if keys is None:
        keys = jax.random.split(key, n)
    elif keys.shape[0] != n:
        raise ValueError(f"keys must hold n = {n} keys, got shape {tuple(keys.shape)}")
    if isinstance(policy, WithMemory):
        return _rollout(env, jax.vmap(policy.step), keys, params, record, on_state, policy.init, policy.begin)
    return _rollout(env, jax.vmap(policy), keys, params, record, on_state)


def seeds_episode_metrics(env: Env, policy: Callable[[Any, jax.Array, jax.Array], jax.Array] | WithMemory,
                          policy_params: Any, key: jax.Array, n: int, params=None, on_state: bool = False,
                          record: Callable | None = None) -> dict:
    """`n` episodes of each trained seed: `policy(policy_params[s], obs, key) -> action` (or a
    `WithMemory` whose `step` takes the seed's parameters first) with `policy_params`
    stacked on a leading [seeds] axis (a vmapped training run's state).

    Seed s runs the episodes `episode_metrics` runs with `split(key, seeds)[s]`; the
    dict's arrays are [seeds, n] (a `record` trace [seeds, n, episode_length, ...]).
    """
    seeds = int(jax.tree.leaves(policy_params)[0].shape[0])
    keys = jax.vmap(lambda k: jax.random.split(k, n))(jax.random.split(key, seeds))
    if isinstance(policy, WithMemory):
        act = jax.vmap(lambda p, obs, k, m: jax.vmap(lambda o, kk, mm: policy.step(p, o, kk, mm))(obs, k, m))
        return _rollout(env, lambda obs, k, m: act(policy_params, obs, k, m), keys, params, record, on_state,
                        policy.init, policy.begin)
    act = jax.vmap(lambda p, obs, k: jax.vmap(lambda o, kk: policy(p, o, kk))(obs, k))
    return _rollout(env, lambda obs, k: act(policy_params, obs, k), keys, params, record, on_state)
