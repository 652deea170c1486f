"""The registry contract for tasks that share an MJCF model with a fully checked one
(:data:`tests.envs.SIBLINGS`: four orchard worker tasks, two Panda tasks).

They step the same physics through the same base class and wrappers as the first task of their
model, on which ``test_registry_loop.py`` runs the whole contract (batching, tracing once, the
non-finite guard, auto-resets). What differs is each task's own observation, reward and reset
draws, so each gets shapes, bounds, finiteness and key-determinism of its reset and steps, from one
unbatched program (reset, then a scan of steps): about a third of the batched pair's compile time.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hrljax
from tests.envs import FULL, SIBLINGS, model_of

STEPS = 12


def test_every_registered_env_is_covered_and_siblings_share_a_fully_checked_model():
    assert sorted(FULL + SIBLINGS) == sorted(hrljax.registered()) and not set(FULL) & set(SIBLINGS)
    assert {"orchard", "panda_avoid", "point_maze"} <= set(FULL)
    models = {model_of(n) for n in FULL}
    assert all(model_of(n) in models and model_of(n).endswith(".xml") for n in SIBLINGS)


@functools.cache
def _sibling_rollout(name: str):
    """One jitted program: the bare env's reset and a scan of its steps over given actions."""
    env = hrljax.make(name)

    def rollout(key, actions):
        state = env.reset(key, env.default_params())

        def body(s, a):
            s = env.step(s, a)
            return s, (s.obs, s.reward, s.done)

        return state.obs, jax.lax.scan(body, state, actions)[1]

    return env, jax.jit(rollout)


@pytest.mark.parametrize("name", SIBLINGS)
def test_sibling_task_reset_and_steps_are_finite_shaped_bounded_and_seeded(name):
    env, rollout = _sibling_rollout(name)
    low, high = env.action_bounds.low, env.action_bounds.high
    actions = jax.random.uniform(jax.random.PRNGKey(2), (STEPS, env.action_size), minval=low, maxval=high)
    a, b, c = (rollout(jax.random.PRNGKey(k), actions) for k in (7, 7, 8))
    first, (obs, reward, done) = a
    assert first.shape == (env.observation_size,) and obs.shape == (STEPS, env.observation_size)
    assert reward.shape == (STEPS,) and done.shape == (STEPS,)
    for o in (first[None], obs):
        assert bool(jnp.all(jnp.isfinite(o)))
        assert bool(jnp.all(env.observation_bounds.contains(o))), f"{name}: obs outside bounds: {o}"
    assert bool(jnp.all(jnp.isfinite(reward)))
    assert jax.tree.leaves(env.default_params()), f"{name} declares no sweep parameters"
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert not np.array_equal(np.asarray(a[0]), np.asarray(c[0])), f"{name}: reset ignores its key"
