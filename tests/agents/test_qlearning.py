"""Tabular Q-learning: the discretiser, the update against the formula, and probe envs."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hrljax
from hrljax.agents.qlearning import Discretiser, QLearningConfig, make_train, q_update

GAMMA = 0.9
PROBE = QLearningConfig(num_envs=8, total_steps=2_000, chunk_steps=400, buckets=(3,), alpha=0.2,
                        gamma=GAMMA, epsilon_end=0.2)
"""Probe obs ∈ [−1, 1] in 3 uniform cells: −1 → 0, 0 → 1, +1 → 2."""
CAR = QLearningConfig(num_envs=16, total_steps=16_000, chunk_steps=8_000)
"""The default 12×12 grid on MountainCar, a short run."""


@functools.cache
def _trained(probe: str, seed: int = 0):
    env = hrljax.make(probe, discrete=True)
    trainer = make_train(PROBE, env)
    state, metrics = jax.jit(trainer.train)(jax.random.PRNGKey(seed))
    return trainer, state, metrics


@functools.cache
def _car_train():
    trainer = make_train(CAR, hrljax.make("mountain_car"))
    return trainer, jax.jit(trainer.train)


def _car_grid(rule: str) -> Discretiser:
    bounds = hrljax.make("mountain_car").observation_bounds
    return Discretiser(bounds.low, bounds.high, (12, 12), rule)


def test_uniform_buckets_on_mountain_car_grid():
    grid = _car_grid("uniform")
    width = 1.8 / 12
    centres = [-1.2 + (k + 0.5) * width for k in range(12)]
    cells = np.asarray(grid(jnp.array([[p, 0.0] for p in centres])))
    np.testing.assert_array_equal(cells[:, 0], np.arange(12))
    np.testing.assert_array_equal(cells[:, 1], 6)  # v = 0 is the lower edge of cell 6 of 12
    edges_and_outside = jnp.array([[-1.2, -0.07], [0.6, 0.07], [-5.0, 5.0], [3.0, -1.0], [-1.19, 0.069]])
    np.testing.assert_array_equal(np.asarray(grid(edges_and_outside)),
                                  [[0, 0], [11, 11], [0, 11], [11, 0], [0, 11]])


def test_uniform_buckets_on_probe_box():
    grid = Discretiser(np.array([-1.0]), np.array([1.0]), (3,))
    obs = jnp.array([-2.0, -1.0, -0.34, -0.32, 0.0, 0.32, 0.34, 1.0, 2.0])[:, None]
    np.testing.assert_array_equal(np.asarray(grid(obs))[:, 0], [0, 0, 0, 1, 1, 1, 2, 2, 2])
    assert grid(jnp.zeros((4, 5, 1))).shape == (4, 5, 1)


def test_round_rule_matches_seed_003_code():
    """The navigation study's `discretize_state`, transcribed (its `abs(lower)` is `-lower` here)."""
    grid = _car_grid("round")
    lower, upper = grid.low.astype(np.float64), grid.high.astype(np.float64)

    def seed003(obs):
        out = []
        for i in range(len(obs)):
            scaling = (obs[i] + abs(lower[i])) / (upper[i] - lower[i])
            new_obs = int(round((12 - 1) * scaling))
            out.append(min(12 - 1, max(0, new_obs)))
        return out

    rng = np.random.default_rng(0)
    obs = rng.uniform(lower * 1.3, upper * 1.3, size=(500, 2)).astype(np.float32)
    expected = np.array([seed003(o) for o in obs.astype(np.float64)])
    np.testing.assert_array_equal(np.asarray(grid(jnp.asarray(obs))), expected)
    np.testing.assert_array_equal(np.asarray(grid(jnp.array([[-1.2, -0.07], [0.6, 0.07], [0.0, 0.0]]))),
                                  [[0, 0], [11, 11], [7, 6]])


def test_single_updates_by_hand():
    q = jnp.zeros((3, 2)).at[2].set(jnp.array([0.5, 2.0]))
    # Two updates of the same entry Q[1, 0]: the second sees the first's result.
    q, td = q_update(q, jnp.array([[1], [1]]), jnp.array([0, 0]), jnp.array([1.0, 0.0]),
                     jnp.array([0.0, 1.0]), jnp.array([[2], [2]]), alpha=0.1, gamma=0.9)
    first = 1.0 + 0.9 * 2.0 - 0.0  # r + γ max Q[s'] − Q[s, a]
    second = 0.0 - 0.1 * first  # terminal: r − Q[s, a]
    np.testing.assert_allclose(np.asarray(td), [first, second], rtol=1e-6)
    expected = np.zeros((3, 2))
    expected[2] = [0.5, 2.0]
    expected[1, 0] = 0.1 * first + 0.1 * second
    np.testing.assert_allclose(np.asarray(q), expected, rtol=1e-6)


def test_first_step_of_a_run_follows_the_formula():
    env = hrljax.make("probe_two_step", discrete=True)
    config = QLearningConfig(num_envs=1, total_steps=1, chunk_steps=1, buckets=(3,), alpha=0.5,
                             gamma=GAMMA, initial_q=0.5)
    trainer = make_train(config, env)
    state, _ = jax.jit(trainer.chunk)(trainer.init(jax.random.PRNGKey(0)))
    changed = np.argwhere(np.asarray(state.q) != 0.5)
    assert changed.tolist() in ([[1, 0]], [[1, 1]])  # only Q[cell(0), a] moved
    # r = 0, s' = cell(1) not terminal: 0.5 + α (0 + γ 0.5 − 0.5).
    np.testing.assert_allclose(float(state.q[tuple(changed[0])]), 0.5 + 0.5 * (GAMMA * 0.5 - 0.5), rtol=1e-6)


def test_truncation_bootstraps_termination_does_not():
    """MountainCar with a 1-step limit: every step is a truncation (the goal is far away)."""
    env = hrljax.make("mountain_car", episode_length=1)
    config = QLearningConfig(num_envs=4, total_steps=4, chunk_steps=4, alpha=0.5, initial_q=1.0)
    trainer = make_train(config, env)
    state, metrics = jax.jit(trainer.chunk)(trainer.init(jax.random.PRNGKey(0)))
    assert float(metrics["episodes"]) == 4
    moved = np.sort(np.asarray(state.q)[np.asarray(state.q) != 1.0])
    # Each update is 1 + α (−1 + γ·1 − 1) on a fresh entry, or a repeat on an entry that moved.
    assert moved.size >= 1
    assert float(moved.max()) == pytest.approx(1.0 + 0.5 * (-1.0 + 0.99 - 1.0), rel=1e-6)


def test_constant_reward_gives_q_one():
    _, state, _ = _trained("probe_constant")
    np.testing.assert_allclose(np.asarray(state.q[1]), [1.0, 1.0], atol=1e-3)


def test_observation_dependent_reward():
    _, state, _ = _trained("probe_obs_reward")
    np.testing.assert_allclose(np.asarray(state.q)[[0, 2]], [[-1.0, -1.0], [1.0, 1.0]], atol=1e-3)


def test_two_steps_discounted():
    _, state, _ = _trained("probe_two_step")
    np.testing.assert_allclose(np.asarray(state.q[1]), [GAMMA, GAMMA], atol=1e-3)
    np.testing.assert_allclose(np.asarray(state.q[2]), [1.0, 1.0], atol=1e-3)


def test_learns_the_rewarded_action():
    trainer, state, metrics = _trained("probe_action_reward")
    q = np.asarray(state.q[1])
    np.testing.assert_allclose(q, [-1.0, 1.0], atol=1e-3)
    assert q[1] > q[0]
    np.testing.assert_array_equal(np.asarray(trainer.act(state, jnp.zeros((3, 1)))), [1, 1, 1])
    assert float(metrics["episode_return"][-1]) > 0.7  # ε = 0.2 at the end: 0.8 on average


def test_mountain_car_runs_and_is_deterministic_per_seed():
    trainer, train = _car_train()
    a, metrics = train(jax.random.PRNGKey(0))
    b, _ = jax.jit(make_train(CAR, hrljax.make("mountain_car")).train)(jax.random.PRNGKey(0))
    c, _ = train(jax.random.PRNGKey(1))
    assert a.q.shape == (12, 12, 3) and a.q.dtype == jnp.float32
    np.testing.assert_array_equal(np.asarray(a.q), np.asarray(b.q))
    assert not np.array_equal(np.asarray(a.q), np.asarray(c.q))
    assert float(jnp.min(a.q)) < 0.0  # −1 rewards have been backed up
    assert int(a.steps) == 16_000 and metrics["steps"].shape == (2,)
    action = trainer.act(a, jnp.zeros((5, 2)))
    assert action.shape == (5,) and action.dtype == jnp.int32


def test_seeds_vmap_like_separate_runs():
    trainer, train = _car_train()
    keys = jax.random.split(jax.random.PRNGKey(3), 2)
    both, _ = jax.jit(jax.vmap(trainer.train))(keys)
    one, _ = train(keys[1])
    np.testing.assert_allclose(np.asarray(both.q[1]), np.asarray(one.q), rtol=1e-5, atol=1e-6)


def test_continuous_env_rejected():
    with pytest.raises(ValueError, match="discrete actions; env 'mountain_car_continuous'"):
        make_train(QLearningConfig(), hrljax.make("mountain_car_continuous"))


def test_bucket_count_must_match_observation():
    with pytest.raises(ValueError, match=r"buckets \(12, 12\).*env 'probe_constant' \(1\)"):
        make_train(QLearningConfig(), hrljax.make("probe_constant", discrete=True))


@pytest.mark.parametrize("field, value, pattern", [
    ("alpha", -1.0, r"QLearningConfig.alpha=-1.0: must be a finite number in \(0, 1\]"),
    ("gamma", 1.5, r"QLearningConfig.gamma=1.5: must be a finite number in \[0, 1\]"),
    ("buckets", (12, 0), r"QLearningConfig.buckets=\(12, 0\): must be integers in \[1, 10000\]"),
    ("bucket_rule", "log", "bucket_rule must be 'uniform' or 'round'"),
    ("epsilon_end", 2.0, r"QLearningConfig.epsilon_end=2.0: must be a finite number in \[0, 1\]"),
])
def test_bad_config_names_field(field, value, pattern):
    with pytest.raises(ValueError, match=pattern):
        QLearningConfig(**{field: value})
