"""Brax's own PPO trains an hrljax env through the adapter."""

from __future__ import annotations

import jax
import numpy as np
import pytest
from brax.training.agents.ppo import train as brax_ppo

import hrljax
from hrljax.envs.brax_adapter import BraxAdapter


def test_adapter_steps_like_the_env():
    env = hrljax.make("point_maze")
    adapter = BraxAdapter(env)
    key = jax.random.PRNGKey(0)
    b, h = jax.jit(adapter.reset)(key), jax.jit(env.reset)(key)
    np.testing.assert_array_equal(np.asarray(b.obs), np.asarray(h.obs))
    action = jax.numpy.array([1.0, 0.0])
    b, h = jax.jit(adapter.step)(b, action), jax.jit(env.step)(h, action)
    np.testing.assert_allclose(np.asarray(b.obs), np.asarray(h.obs), atol=1e-6)
    assert adapter.observation_size == 4 and adapter.action_size == 2


@pytest.mark.slow
def test_brax_ppo_learns_probe_action_reward():
    # learning rate 1e-3: with 3e-3, seed 0 learned the wrong sign (action -1) once LLVM compiled
    # without its optimisations (HRLJAX_FAST_COMPILE, hrljax/runtime.py); with 1e-3, seeds 0-5
    # all reach action > 0.99 with either code generation
    env = BraxAdapter(hrljax.make("probe_action_reward"))
    make_policy, params, metrics = brax_ppo.train(
        env, num_timesteps=20_000, episode_length=10, num_envs=16, batch_size=16, num_minibatches=4,
        unroll_length=5, num_updates_per_batch=4, learning_rate=1e-3, entropy_cost=1e-3,
        num_evals=2, seed=0, normalize_observations=False)
    policy = make_policy(params, deterministic=True)
    action, _ = policy(jax.numpy.zeros((1, 1)), jax.random.PRNGKey(0))
    assert float(action[0, 0]) > 0.5
    assert float(metrics["eval/episode_reward"]) > 0.5


def test_discrete_env_rejected():
    with pytest.raises(ValueError, match="continuous actions"):
        BraxAdapter(hrljax.make("mountain_car"))
