"""Probe semantics: each probe's obs / reward / done sequence, both action variants."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hrljax
from hrljax.envs import wrap

PROBES = ["probe_action_reward", "probe_constant", "probe_obs_reward", "probe_two_step"]
VARIANTS = [False, True]
B = 16


def _rollout(env, actions, key=0, scale=None):
    """Batched auto-reset rollout of `actions` [T, B, ...]; returns obs_before, obs, reward, done, trunc."""
    wrapped = wrap(env, batch_size=B)
    params = env.default_params()
    if scale is not None:
        params = params.replace(reward_scale=jnp.float32(scale))

    @jax.jit
    def run(key, params):
        def body(state, action):
            nxt = wrapped.step(state, action)
            return nxt, (state.obs, nxt.info["final_obs"], nxt.reward, nxt.done, nxt.info["truncation"])

        return jax.lax.scan(body, wrapped.reset(key, params), actions)[1]

    return [np.asarray(x) for x in run(jax.random.PRNGKey(key), params)]


def _random_actions(env, steps, key=1):
    if env.discrete_actions:
        return jax.random.randint(jax.random.PRNGKey(key), (steps, B), 0, 2)
    return jax.random.uniform(jax.random.PRNGKey(key), (steps, B, 1), minval=-1.0, maxval=1.0)


@pytest.mark.parametrize("discrete", VARIANTS)
def test_spaces(discrete):
    for name in PROBES:
        env = hrljax.make(name, discrete=discrete)
        assert env.discrete_actions is discrete and env.action_size == (2 if discrete else 1)
        assert env.observation_size == 1 and env.episode_length == 10
        assert env.action_bounds.size == 1
        assert jax.tree.leaves(env.default_params())
        obs = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), B)).obs
        assert env.deterministic == bool(np.all(obs == obs[0])), name


@pytest.mark.parametrize("discrete", VARIANTS)
def test_constant(discrete):
    env = hrljax.make("probe_constant", discrete=discrete)
    before, after, reward, done, trunc = _rollout(env, _random_actions(env, 4))
    np.testing.assert_array_equal(before, 0.0)
    np.testing.assert_array_equal(after, 0.0)
    np.testing.assert_array_equal(reward, 1.0)
    np.testing.assert_array_equal(done, 1.0)
    np.testing.assert_array_equal(trunc, 0.0)


@pytest.mark.parametrize("discrete", VARIANTS)
def test_obs_reward(discrete):
    env = hrljax.make("probe_obs_reward", discrete=discrete)
    before, _, reward, done, trunc = _rollout(env, _random_actions(env, 8))
    assert set(np.unique(before).tolist()) == {-1.0, 1.0}  # both signs drawn in 8 x 16 episodes
    np.testing.assert_array_equal(reward, before[..., 0])
    np.testing.assert_array_equal(done, 1.0)
    np.testing.assert_array_equal(trunc, 0.0)
    first = [float(env.reset(jax.random.PRNGKey(k)).obs[0]) for k in range(32)]
    assert 4 <= sum(o > 0 for o in first) <= 28


@pytest.mark.parametrize("discrete", VARIANTS)
def test_two_step(discrete):
    env = hrljax.make("probe_two_step", discrete=discrete)
    before, after, reward, done, trunc = _rollout(env, _random_actions(env, 6))
    col = lambda x: x.reshape(6, B, -1)[:, :, 0]  # noqa: E731
    np.testing.assert_array_equal(col(before), np.tile([[0.0], [1.0]], (3, B)))
    np.testing.assert_array_equal(col(after), 1.0)
    np.testing.assert_array_equal(reward, np.tile([[0.0], [1.0]], (3, B)))
    np.testing.assert_array_equal(done, np.tile([[0.0], [1.0]], (3, B)))
    np.testing.assert_array_equal(trunc, 0.0)


@pytest.mark.parametrize("discrete", VARIANTS)
def test_action_reward(discrete):
    env = hrljax.make("probe_action_reward", discrete=discrete)
    actions = _random_actions(env, 4)
    before, _, reward, done, _ = _rollout(env, actions)
    np.testing.assert_array_equal(before, 0.0)
    np.testing.assert_array_equal(done, 1.0)
    if discrete:
        np.testing.assert_array_equal(reward, np.where(np.asarray(actions) == 1, 1.0, -1.0))
    else:
        np.testing.assert_allclose(reward, np.asarray(actions)[..., 0], rtol=1e-6)
        state = env.reset(jax.random.PRNGKey(0))
        assert float(env.step(state, jnp.float32([3.0])).reward) == 1.0  # clipped: the optimum is a = +1
        assert float(env.step(state, jnp.float32([-3.0])).reward) == -1.0


@pytest.mark.parametrize("name", PROBES)
def test_reward_scale_multiplies_rewards(name):
    env = hrljax.make(name)
    actions = _random_actions(env, 4)
    _, _, base, _, _ = _rollout(env, actions)
    _, _, scaled, _, _ = _rollout(env, actions, scale=-2.5)
    np.testing.assert_allclose(scaled, -2.5 * base, rtol=1e-6)
    assert hrljax.make(name, reward_scale=3.0).default_params().reward_scale == np.float32(3.0)
