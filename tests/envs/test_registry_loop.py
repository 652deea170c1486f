"""The contract, checked for every registered env: shapes, bounds, determinism, batching, tracing,
and (MJX envs) the non-finite guard.

Compiling an MJX step takes 10–15 s on 2 cores, so every test of one env shares the same four
jitted programs (:func:`_programs`): the batched wrapped ``reset`` / ``step`` and the single
wrapped ``reset`` / ``step``. Each counts how often it was traced; the tracing test asserts that
all the others' calls — new keys, new params, states coming back from the step itself, an
auto-reset — never traced either a second time.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hrljax
from hrljax.envs import wrap

B = 4
STEPS = 12


@functools.cache
def _programs(name: str) -> dict:
    """The env's four shared jitted programs and their trace counters."""
    env = hrljax.make(name)
    batched, single = wrap(env, batch_size=B), wrap(env)
    traces = {"batched_reset": 0, "batched_step": 0, "reset": 0, "step": 0}

    def counted(label, fn):
        def traced(*args):
            traces[label] += 1
            return fn(*args)

        return jax.jit(traced)

    return dict(env=env, traces=traces,
                batched_reset=counted("batched_reset", lambda keys, params: batched.reset(keys, params)),
                batched_step=counted("batched_step", batched.step),
                reset=counted("reset", lambda key, params: single.reset(key, params)),
                step=counted("step", single.step))


def _rollout(name, key, steps=STEPS):
    """Batched rollout with random actions in the declared action box: the first obs and, per
    step, (obs, reward, done)."""
    p = _programs(name)
    env = p["env"]
    reset_key, act_key = jax.random.split(key)
    state = p["batched_reset"](jax.random.split(reset_key, B), env.default_params())
    first = state.obs
    low, high = env.action_bounds.low, env.action_bounds.high
    actions = jax.random.uniform(act_key, (steps, B, env.action_size), minval=low, maxval=high)
    out = []
    for t in range(steps):
        state = p["batched_step"](state, actions[t])
        out.append((state.obs, state.reward, state.done))
    obs, reward, done = (jnp.stack(x) for x in zip(*out))
    return first, (obs, reward, done)


@pytest.mark.parametrize("name", hrljax.registered())
def test_reset_and_step_are_finite_shaped_and_bounded(name):
    env = _programs(name)["env"]
    first, (obs, reward, done) = _rollout(name, jax.random.PRNGKey(1))
    for o in (first, *obs):
        assert o.shape == (B, env.observation_size)
        assert bool(jnp.all(jnp.isfinite(o)))
        assert bool(jnp.all(env.observation_bounds.contains(o))), f"{name}: obs outside bounds: {o}"
    assert reward.shape == (STEPS, B) and done.shape == (STEPS, B)
    assert bool(jnp.all(jnp.isfinite(reward)))


@pytest.mark.parametrize("name", hrljax.registered())
def test_same_key_same_trajectory_other_key_other(name):
    env = _programs(name)["env"]
    a = _rollout(name, jax.random.PRNGKey(7))
    b = _rollout(name, jax.random.PRNGKey(7))
    c = _rollout(name, jax.random.PRNGKey(8))
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    if getattr(env.unwrapped, "deterministic", False):  # probes whose reset draws nothing from the key
        np.testing.assert_array_equal(np.asarray(a[0]), np.asarray(c[0]))
    else:
        assert not np.array_equal(np.asarray(a[0]), np.asarray(c[0]))


@pytest.mark.parametrize("name", hrljax.registered())
def test_vmapped_batch_equals_per_env_loop(name):
    p = _programs(name)
    env = p["env"]
    keys = jax.random.split(jax.random.PRNGKey(3), B)
    actions = jax.random.uniform(jax.random.PRNGKey(4), (5, B, env.action_size), minval=-1.0, maxval=1.0)
    sb = p["batched_reset"](keys, env.default_params())
    singles = [p["reset"](k, env.default_params()) for k in keys]
    for t in range(actions.shape[0]):
        sb = p["batched_step"](sb, actions[t])
        singles = [p["step"](s, actions[t, i]) for i, s in enumerate(singles)]
        for i, s in enumerate(singles):
            # float32 contact physics: batched and single programs fuse differently.
            np.testing.assert_allclose(np.asarray(sb.obs[i]), np.asarray(s.obs), rtol=1e-4, atol=1e-3)
            np.testing.assert_allclose(np.asarray(sb.reward[i]), np.asarray(s.reward), rtol=1e-6, atol=1e-6)
            np.testing.assert_array_equal(np.asarray(sb.done[i]), np.asarray(s.done))


@pytest.mark.parametrize("name", hrljax.registered(mjx_only=True))
def test_nan_physics_ends_episode_and_autoreset_restores(name):
    p = _programs(name)
    env = p["env"]
    state = p["reset"](jax.random.PRNGKey(0), env.default_params())
    poisoned = state.replace(data=state.data.replace(qpos=state.data.qpos.at[0].set(jnp.nan)))
    after = p["step"](poisoned, jnp.zeros(env.action_size))
    assert float(after.done) == 1.0
    assert float(after.metrics["nonfinite"]) == 1.0
    assert float(after.info["truncation"]) == 0.0
    assert np.isfinite(np.asarray(after.obs)).all()
    assert np.isfinite(np.asarray(after.info["final_obs"])).all()
    assert np.isfinite(np.asarray(after.data.qpos)).all() and np.isfinite(np.asarray(after.data.qvel)).all()
    assert int(after.info["steps"]) == 0
    again = p["step"](after, jnp.zeros(env.action_size))
    assert float(again.metrics["nonfinite"]) == 0.0 and float(again.done) == 0.0


@pytest.mark.parametrize("name", hrljax.registered())
def test_step_traced_once_even_when_sweep_params_change(name):
    p = _programs(name)
    env = p["env"]
    params = env.default_params()
    assert jax.tree.leaves(params), f"{name} declares no sweep parameters"
    for i in range(3):
        changed = jax.tree.map(lambda x: x * (1.0 + 0.25 * i), params)
        state = p["reset"](jax.random.PRNGKey(i), changed)
        for _ in range(2):
            state = p["step"](state, jnp.zeros(env.action_size))
    # a whole episode, so that the auto-reset's fresh state comes back through the step
    state = p["reset"](jax.random.PRNGKey(9), params)
    for _ in range(env.episode_length + 1):
        state = p["step"](state, jnp.zeros(env.action_size))
    _rollout(name, jax.random.PRNGKey(11), steps=3)
    assert p["traces"] == {"batched_reset": 1, "batched_step": 1, "reset": 1, "step": 1}, p["traces"]
