"""Double DQN on discrete probe environments whose right answers are known (rejax / cleanrl style)."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hrljax
from hrljax.agents.dqn import DQNConfig, epsilon_greedy, linear_epsilon, make_train
from hrljax.agents.dqn.losses import q_target

GAMMA = 0.9
TINY = dict(num_envs=4, total_steps=3_000, chunk_steps=1_000, learning_starts=200, batch_size=32,
            buffer_size=2_000, gamma=GAMMA, lr=3e-3, hidden=(32, 32), updates_per_step=2,
            exploration_fraction=0.5)
CONFIGS = {
    # CleanRL's scheme: a hard copy every 50 updates, MSE loss.
    "hard": DQNConfig(**TINY, target_update_every=50, tau=1.0, loss="mse"),
    # Polyak averaging every update, Huber loss.
    "polyak": DQNConfig(**TINY, target_update_every=1, tau=0.05, loss="huber"),
}


@functools.cache
def _train_fn(setting: str, probe: str):
    env = hrljax.make(probe, discrete=True)
    trainer = make_train(CONFIGS[setting], env)
    return trainer, jax.jit(trainer.train)


@functools.cache
def _trained(setting: str, probe: str, seed: int = 0):
    trainer, train = _train_fn(setting, probe)
    state, metrics = train(jax.random.PRNGKey(seed))
    return trainer, state, metrics


def _q(trainer, state, obs):
    """Q float32 [n, 2] at observations `obs` (a list of scalars)."""
    return np.asarray(trainer.networks.q.apply(state.params, jnp.asarray(obs, jnp.float32)[:, None]))


def test_constant_reward_gives_q_one():
    trainer, state, _ = _trained("hard", "probe_constant")
    np.testing.assert_allclose(_q(trainer, state, [0.0]), 1.0, atol=0.1)


def test_observation_dependent_reward():
    trainer, state, _ = _trained("hard", "probe_obs_reward")
    q = _q(trainer, state, [-1.0, 1.0])
    np.testing.assert_allclose(q, [[-1.0, -1.0], [1.0, 1.0]], atol=0.15)


@pytest.mark.parametrize("setting", sorted(CONFIGS))
def test_two_steps_discounted(setting):
    trainer, state, _ = _trained(setting, "probe_two_step")
    q = _q(trainer, state, [0.0, 1.0])
    np.testing.assert_allclose(q, [[GAMMA, GAMMA], [1.0, 1.0]], atol=0.1)


@pytest.mark.parametrize("setting", sorted(CONFIGS))
def test_learns_the_rewarded_action(setting):
    trainer, state, metrics = _trained(setting, "probe_action_reward")
    q = _q(trainer, state, [0.0])[0]
    np.testing.assert_allclose(q, [-1.0, 1.0], atol=0.15)
    assert int(trainer.act(state, jnp.zeros((1,)))) == 1
    np.testing.assert_array_equal(np.asarray(trainer.act(state, jnp.zeros((3, 1)))), [1, 1, 1])
    # ε ends at 0.05 half-way through, so the last chunk mostly acts greedily.
    assert float(metrics["episode_return"][-1]) > 0.8


def test_metrics_and_counters():
    trainer, state, metrics = _trained("hard", "probe_constant")
    assert trainer.num_chunks == 3
    np.testing.assert_array_equal(np.asarray(metrics["steps"]), [1_000, 2_000, 3_000])
    assert int(state.steps) == 3_000
    # Updates start at step 200 (after the 50th vectorised step): 2 per step for the 700 left.
    assert int(state.updates) == 2 * (750 - 49)
    eps = np.asarray(metrics["epsilon"])
    assert eps[0] > eps[1] > eps[2] == pytest.approx(0.05)
    assert np.all(np.isfinite(np.asarray(metrics["loss"])))


def test_same_seed_same_parameters_other_seed_different():
    env = hrljax.make("probe_action_reward", discrete=True)
    train = jax.jit(make_train(CONFIGS["hard"], env).train)  # a fresh trainer, compiled anew
    a = train(jax.random.PRNGKey(0))[0].params
    b = _trained("hard", "probe_action_reward", 0)[1].params
    c = _trained("hard", "probe_action_reward", 1)[1].params
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert any(not np.array_equal(np.asarray(x), np.asarray(z)) for x, z in zip(jax.tree.leaves(a), jax.tree.leaves(c)))


def test_seeds_vmap_like_separate_runs():
    trainer, train = _train_fn("hard", "probe_two_step")
    keys = jax.random.split(jax.random.PRNGKey(5), 2)
    both, _ = jax.jit(jax.vmap(trainer.train))(keys)
    one, _ = train(keys[1])
    for x, y in zip(jax.tree.leaves(both.params), jax.tree.leaves(one.params)):
        # Batched matmuls round differently; a seed mix-up would differ by the weights' own scale.
        np.testing.assert_allclose(np.asarray(x[1]), np.asarray(y), rtol=1e-2, atol=2e-3)
    np.testing.assert_array_equal(np.asarray(both.steps), [3_000, 3_000])


def test_runs_on_mountain_car():
    env = hrljax.make("mountain_car")
    config = DQNConfig(num_envs=8, total_steps=1_600, chunk_steps=800, learning_starts=400, batch_size=32,
                       buffer_size=1_000, hidden=(32, 32), target_update_every=20)
    trainer = make_train(config, env)
    state, metrics = jax.jit(trainer.train)(jax.random.PRNGKey(0))
    assert state.buffer.data.action.dtype == jnp.int32
    assert all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree.leaves(state.params))
    action = trainer.act(state, jnp.zeros((5, 2)))
    assert action.shape == (5,) and action.dtype == jnp.int32
    assert set(np.asarray(action).tolist()) <= {0, 1, 2}


def test_double_q_target_by_hand():
    online = jnp.array([[1.0, 3.0, 2.0], [0.0, -1.0, 5.0]])  # picks actions 1 and 2
    target = jnp.array([[10.0, 20.0, 30.0], [4.0, 5.0, 6.0]])
    reward, terminal = jnp.array([1.0, 2.0]), jnp.array([0.0, 1.0])
    y = q_target(online, target, reward, terminal, 0.5, double=True)
    np.testing.assert_allclose(np.asarray(y), [1.0 + 0.5 * 20.0, 2.0])
    y = q_target(online, target, reward, terminal, 0.5, double=False)
    np.testing.assert_allclose(np.asarray(y), [1.0 + 0.5 * 30.0, 2.0])


def test_epsilon_schedule_and_greedy():
    eps = [float(linear_epsilon(t, 1.0, 0.1, 100)) for t in (0, 50, 100, 1_000)]
    np.testing.assert_allclose(eps, [1.0, 0.55, 0.1, 0.1], rtol=1e-6)
    q = jnp.tile(jnp.array([0.0, 0.0, 1.0]), (1_000, 1))
    np.testing.assert_array_equal(np.asarray(epsilon_greedy(jax.random.PRNGKey(0), q, 0.0)), 2)
    uniform = np.asarray(epsilon_greedy(jax.random.PRNGKey(0), q, 1.0))
    assert set(uniform.tolist()) == {0, 1, 2} and 0.25 < np.mean(uniform == 2) < 0.42


def test_continuous_env_rejected():
    with pytest.raises(ValueError, match="discrete actions; env 'probe_constant'"):
        make_train(CONFIGS["hard"], hrljax.make("probe_constant"))


@pytest.mark.parametrize("field, value, pattern", [
    ("lr", -1.0, "lr must be > 0, got -1"),
    ("gamma", 1.5, r"gamma must be in \[0, 1\]"),
    ("tau", 0.0, r"tau must be in \(0, 1\]"),
    ("loss", "l1", "loss must be 'mse' or 'huber'"),
    ("target_update_every", 0, "target_update_every must be > 0"),
    ("exploration_fraction", -0.1, r"exploration_fraction must be in \[0, 1\]"),
    ("buffer_size", 2, r"buffer_size \(2\) must be >= num_envs \(4\)"),
])
def test_bad_config_names_field(field, value, pattern):
    with pytest.raises(ValueError, match=pattern):
        DQNConfig(**{"num_envs": 4, "chunk_steps": 1_000, field: value})
