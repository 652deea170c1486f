"""The contract, checked for every registered env: shapes, bounds, determinism, batching, tracing."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hrljax
from hrljax.envs import wrap

B = 4
STEPS = 12


def _rollout(env, key, steps=STEPS):
    """Jitted batched rollout with random actions in the declared action box."""
    batched = wrap(env, batch_size=B)
    low, high = env.action_bounds.low, env.action_bounds.high

    @jax.jit
    def run(key):
        reset_key, act_key = jax.random.split(key)
        state = batched.reset(reset_key)
        actions = jax.random.uniform(act_key, (steps, B, env.action_size), minval=low, maxval=high)

        def body(state, action):
            state = batched.step(state, action)
            return state, (state.obs, state.reward, state.done)

        return jax.lax.scan(body, state, actions)

    return run(key)


@pytest.mark.parametrize("name", hrljax.registered())
def test_reset_and_step_are_finite_shaped_and_bounded(make_env, name):
    env = make_env(name)
    first = jax.jit(wrap(env, batch_size=B).reset)(jax.random.PRNGKey(0))
    _, (obs, reward, done) = _rollout(env, jax.random.PRNGKey(1))
    for o in (first.obs, *obs):
        assert o.shape == (B, env.observation_size)
        assert bool(jnp.all(jnp.isfinite(o)))
        assert bool(jnp.all(env.observation_bounds.contains(o))), f"{name}: obs outside bounds: {o}"
    assert reward.shape == (STEPS, B) and done.shape == (STEPS, B)
    assert bool(jnp.all(jnp.isfinite(reward)))


@pytest.mark.parametrize("name", hrljax.registered())
def test_same_key_same_trajectory_other_key_other(make_env, name):
    env = make_env(name)
    _, a = _rollout(env, jax.random.PRNGKey(7))
    _, b = _rollout(env, jax.random.PRNGKey(7))
    _, c = _rollout(env, jax.random.PRNGKey(8))
    for x, y in zip(a, b):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    if getattr(env.unwrapped, "deterministic", False):  # probes whose reset draws nothing from the key
        np.testing.assert_array_equal(np.asarray(a[0]), np.asarray(c[0]))
    else:
        assert not np.array_equal(np.asarray(a[0]), np.asarray(c[0]))


@pytest.mark.parametrize("name", hrljax.registered())
def test_vmapped_batch_equals_per_env_loop(make_env, name):
    env = make_env(name)
    single = wrap(env)
    batched = wrap(env, batch_size=B)
    keys = jax.random.split(jax.random.PRNGKey(3), B)
    actions = jax.random.uniform(jax.random.PRNGKey(4), (5, B, env.action_size), minval=-1.0, maxval=1.0)
    step_b, step_1 = jax.jit(batched.step), jax.jit(single.step)
    sb = jax.jit(batched.reset)(keys)
    singles = [jax.jit(single.reset)(k) for k in keys]
    for t in range(actions.shape[0]):
        sb = step_b(sb, actions[t])
        singles = [step_1(s, actions[t, i]) for i, s in enumerate(singles)]
        for i, s in enumerate(singles):
            # float32 contact physics: batched and single programs fuse differently.
            np.testing.assert_allclose(np.asarray(sb.obs[i]), np.asarray(s.obs), rtol=1e-4, atol=1e-3)
            np.testing.assert_allclose(np.asarray(sb.reward[i]), np.asarray(s.reward), rtol=1e-6, atol=1e-6)
            np.testing.assert_array_equal(np.asarray(sb.done[i]), np.asarray(s.done))


@pytest.mark.parametrize("name", hrljax.registered())
def test_step_traced_once_even_when_sweep_params_change(make_env, name):
    env = make_env(name)
    wrapped = wrap(env)
    traces = {"step": 0, "reset": 0}

    def step(state, action):
        traces["step"] += 1
        return wrapped.step(state, action)

    def reset(key, params):
        traces["reset"] += 1
        return wrapped.reset(key, params)

    step, reset = jax.jit(step), jax.jit(reset)
    action = jnp.zeros(env.action_size)
    params = env.default_params()
    leaves = jax.tree.leaves(params)
    assert leaves, f"{name} declares no sweep parameters"
    for i in range(3):
        changed = jax.tree.map(lambda x: x * (1.0 + 0.25 * i), params)
        state = reset(jax.random.PRNGKey(i), changed)
        for _ in range(2):
            state = step(state, action)
    assert traces == {"step": 1, "reset": 1}
