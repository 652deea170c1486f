"""The contract, checked for every registered env: shapes, bounds, determinism, batching, tracing,
and (MJX envs) the non-finite guard.

Compiling an MJX env's batched `reset` and `step` takes 25–80 s on 2 cores, so every test of
one env shares the same two jitted programs (`_programs`), the batched wrapped `reset` /
`step` of `make train`. Each counts how often it was traced; the tracing test asserts that
all the others' calls — new keys, new params, states coming back from the step itself, an
auto-reset, a poisoned state — never traced either a second time. (The unbatched wrapper and
batched-against-per-env auto-resets are checked on cheaper envs in `test_wrappers.py`; a
second pair of programs per env here cost ~30 s each, a third of `make test`'s time.)

Several tasks share one MJCF model (the five orchard tasks, the three Panda tasks): they step the
same physics through the same base class and wrappers, and differ in their observation, reward and
reset draws. The whole contract runs on the first registered task of each model
(`tests.envs.FULL`); each other task gets what its own code decides from one unbatched
program in `test_registry_siblings.py` (a file of its own, so that `pytest -n 2 --dist
loadfile` can run the two halves side by side).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hrljax
from hrljax.envs import wrap
from tests.envs import FULL

B = 4
STEPS = 12


@functools.cache
def _programs(name: str) -> dict:
    """The env's two shared jitted programs and their trace counters."""
    env = hrljax.make(name)
    batched = wrap(env, batch_size=B)
    traces = {"batched_reset": 0, "batched_step": 0}

    def counted(label, fn):
        def traced(*args):
            traces[label] += 1
            return fn(*args)

        return jax.jit(traced)

    return dict(env=env, traces=traces,
                batched_reset=counted("batched_reset", lambda keys, params: batched.reset(keys, params)),
                batched_step=counted("batched_step", batched.step))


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


@pytest.mark.parametrize("name", FULL)
def test_reset_and_step_are_finite_shaped_and_bounded(name):
    env = _programs(name)["env"]
    first, (obs, reward, done) = _rollout(name, jax.random.PRNGKey(1))
    for o in (first, *obs):
        assert o.shape == (B, env.observation_size)
        assert bool(jnp.all(jnp.isfinite(o)))
        assert bool(jnp.all(env.observation_bounds.contains(o))), f"{name}: obs outside bounds: {o}"
    assert reward.shape == (STEPS, B) and done.shape == (STEPS, B)
    assert bool(jnp.all(jnp.isfinite(reward)))


@pytest.mark.parametrize("name", FULL)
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


@pytest.mark.parametrize("name", FULL)
def test_an_env_in_the_batch_depends_only_on_its_own_key_and_actions(name):
    """Env j of a batch follows the same trajectory whatever its place in the batch and whoever
    its neighbours are: keys (k0, k1, k2, k3) against (k3, k4, k5, k0), each key with its own actions."""
    p = _programs(name)
    env = p["env"]
    keys = jax.random.split(jax.random.PRNGKey(3), 6)
    acts = jax.random.uniform(jax.random.PRNGKey(4), (5, 6, env.action_size), minval=-1.0, maxval=1.0)
    acts = env.action_bounds.low + (acts + 1.0) / 2.0 * (env.action_bounds.high - env.action_bounds.low)
    order_a, order_b = np.array([0, 1, 2, 3]), np.array([3, 4, 5, 0])
    sa = p["batched_reset"](keys[order_a], env.default_params())
    sb = p["batched_reset"](keys[order_b], env.default_params())
    pairs = ((0, 3), (3, 0))  # (place in a, place in b) of k0 and of k3
    for t in range(acts.shape[0] + 1):
        for i, j in pairs:
            # the same program, but a different SIMD lane: allow float32 rounding
            np.testing.assert_allclose(np.asarray(sa.obs[i]), np.asarray(sb.obs[j]), rtol=1e-4, atol=1e-3)
            np.testing.assert_allclose(np.asarray(sa.reward[i]), np.asarray(sb.reward[j]), rtol=1e-5, atol=1e-5)
            np.testing.assert_array_equal(np.asarray(sa.done[i]), np.asarray(sb.done[j]))
        if t < acts.shape[0]:
            sa = p["batched_step"](sa, acts[t][order_a])
            sb = p["batched_step"](sb, acts[t][order_b])


@pytest.mark.parametrize("name", [n for n in hrljax.registered(mjx_only=True) if n in FULL])
def test_nan_physics_ends_episode_and_autoreset_restores(name):
    """A non-finite state ends its own episode (not a truncation), is replaced by a fresh one,
    and leaves the other envs of the batch exactly as an unpoisoned step does."""
    p = _programs(name)
    env = p["env"]
    state = p["batched_reset"](jax.random.split(jax.random.PRNGKey(0), B), env.default_params())
    zeros = jnp.zeros((B, env.action_size))
    clean = p["batched_step"](state, zeros)
    poisoned = state.replace(data=state.data.replace(qpos=state.data.qpos.at[0, 0].set(jnp.nan)))
    after = p["batched_step"](poisoned, zeros)
    assert float(after.done[0]) == 1.0
    assert float(after.metrics["nonfinite"][0]) == 1.0
    assert float(after.info["truncation"][0]) == 0.0
    assert int(after.info["steps"][0]) == 0
    for x in (after.obs, after.info["final_obs"], after.data.qpos, after.data.qvel):
        assert np.isfinite(np.asarray(x)).all()
    np.testing.assert_array_equal(np.asarray(after.metrics["nonfinite"][1:]), 0.0)
    for x, y in ((after.obs, clean.obs), (after.reward, clean.reward), (after.done, clean.done)):
        np.testing.assert_array_equal(np.asarray(x[1:]), np.asarray(y[1:]))
    again = p["batched_step"](after, zeros)
    assert float(again.metrics["nonfinite"][0]) == 0.0 and float(again.done[0]) == 0.0


@pytest.mark.parametrize("name", FULL)
def test_step_traced_once_even_when_sweep_params_change(name):
    p = _programs(name)
    env = p["env"]
    params = env.default_params()
    assert jax.tree.leaves(params), f"{name} declares no sweep parameters"
    zeros = jnp.zeros((B, env.action_size))
    for i in range(3):
        changed = jax.tree.map(lambda x: x * (1.0 + 0.25 * i), params)
        state = p["batched_reset"](jax.random.split(jax.random.PRNGKey(i), B), changed)
        for _ in range(2):
            state = p["batched_step"](state, zeros)
    # a whole episode, so that the auto-reset's fresh state comes back through the step
    state = p["batched_reset"](jax.random.split(jax.random.PRNGKey(9), B), params)
    ended = np.zeros(B, bool)
    for _ in range(env.episode_length + 1):
        state = p["batched_step"](state, zeros)
        ended |= np.asarray(state.done) > 0
    assert ended.all(), f"{name}: some episode never ended in {env.episode_length + 1} steps"
    _rollout(name, jax.random.PRNGKey(11), steps=3)
    assert p["traces"] == {"batched_reset": 1, "batched_step": 1}, p["traces"]
