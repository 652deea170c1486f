"""Shared agent plumbing: GAE against a Python loop, replay wrap-around and sampling,
transitions from env states, Polyak updates, running stats, and exploration noise."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hrljax.agents.common import (
    OUState,
    RunningStats,
    Transition,
    gae,
    gaussian_noise,
    normalise,
    ou_init,
    ou_reset,
    ou_step,
    polyak,
    replay_add,
    replay_init,
    replay_sample,
    stats_init,
    stats_update,
    transition,
)
from hrljax.envs.base import State

OBS_DIM, ACT_DIM = 3, 2


def _gae_loop(rewards, values, next_values, terminals, dones, gamma, lam):
    """Reference GAE: a plain Python double loop (over envs, then backwards over time)."""
    T, B = rewards.shape
    f32 = np.float32
    gamma, lam = f32(gamma), f32(lam)
    advantages = np.zeros((T, B), f32)
    for b in range(B):
        next_advantage = f32(0.0)
        for t in reversed(range(T)):
            delta = rewards[t, b] + gamma * (f32(1.0) - terminals[t, b]) * next_values[t, b] - values[t, b]
            next_advantage = delta + gamma * lam * (f32(1.0) - dones[t, b]) * next_advantage
            advantages[t, b] = next_advantage
    return advantages, advantages + values


def test_gae_scan_matches_python_loop():
    rng = np.random.default_rng(0)
    T, B = 12, 5
    rewards, values, next_values = rng.normal(size=(3, T, B)).astype(np.float32)
    terminals = (rng.random((T, B)) < 0.15).astype(np.float32)
    truncations = ((rng.random((T, B)) < 0.15) & (terminals == 0)).astype(np.float32)
    dones = np.maximum(terminals, truncations)
    assert terminals.sum() > 0 and truncations.sum() > 0, "the data must exercise both episode ends"
    gamma, lam = 0.97, 0.9

    adv, ret = jax.jit(gae)(rewards, values, next_values, terminals, dones, gamma, lam)
    ref_adv, ref_ret = _gae_loop(rewards, values, next_values, terminals, dones, gamma, lam)
    np.testing.assert_allclose(np.asarray(adv), ref_adv, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(np.asarray(ret), ref_ret, rtol=1e-6, atol=1e-6)


def test_gae_truncation_bootstraps_but_stops_recursion():
    # One env, two steps; step 0 is truncated: it bootstraps from next_values[0] (the true final
    # obs) but step 1's advantage must not leak into step 0.
    ones = jnp.ones((2, 1))
    zeros = jnp.zeros((2, 1))
    dones = jnp.array([[1.0], [0.0]])
    adv, _ = gae(ones, zeros, 2.0 * ones, zeros, dones, 0.5, 1.0)
    np.testing.assert_allclose(np.asarray(adv[:, 0]), [1.0 + 0.5 * 2.0, 1.0 + 0.5 * 2.0])
    # The same step as a true termination: no bootstrap.
    adv, _ = gae(ones, zeros, 2.0 * ones, dones, dones, 0.5, 1.0)
    np.testing.assert_allclose(np.asarray(adv[0, 0]), 1.0)


def _example() -> Transition:
    return Transition(
        obs=jnp.zeros(OBS_DIM),
        action=jnp.zeros(ACT_DIM),
        reward=jnp.zeros(()),
        terminal=jnp.zeros(()),
        next_obs=jnp.zeros(OBS_DIM),
    )


def _batch(values: np.ndarray) -> Transition:
    """A batch whose every field encodes `values` [B], so stored order can be read back."""
    v = jnp.asarray(values, jnp.float32)
    return Transition(
        obs=jnp.repeat(v[:, None], OBS_DIM, axis=1),
        action=jnp.repeat(v[:, None], ACT_DIM, axis=1),
        reward=v,
        terminal=v,
        next_obs=jnp.repeat(v[:, None] + 0.5, OBS_DIM, axis=1),
    )


def test_replay_wraps_around_overwriting_oldest():
    buffer = replay_init(_example(), capacity=10)
    assert buffer.capacity == 10
    assert buffer.data.obs.shape == (10, OBS_DIM) and buffer.data.reward.shape == (10,)
    add = jax.jit(replay_add)
    expected_pos, expected_size = [4, 8, 2], [4, 8, 10]
    for i in range(3):
        buffer = add(buffer, _batch(np.arange(4 * i, 4 * i + 4) + 1.0))
        assert int(buffer.position) == expected_pos[i]
        assert int(buffer.size) == expected_size[i]
    # Items 1..12 written in order; 11 and 12 overwrote slots 0 and 1 (items 1 and 2).
    stored = np.array([11, 12, 3, 4, 5, 6, 7, 8, 9, 10], np.float32)
    np.testing.assert_array_equal(np.asarray(buffer.data.reward), stored)
    np.testing.assert_array_equal(np.asarray(buffer.data.terminal), stored)
    np.testing.assert_array_equal(np.asarray(buffer.data.obs), np.repeat(stored[:, None], OBS_DIM, 1))
    np.testing.assert_array_equal(np.asarray(buffer.data.action), np.repeat(stored[:, None], ACT_DIM, 1))
    np.testing.assert_array_equal(
        np.asarray(buffer.data.next_obs), np.repeat(stored[:, None] + 0.5, OBS_DIM, 1)
    )


def test_replay_add_rejects_batch_larger_than_capacity():
    buffer = replay_init(_example(), capacity=3)
    with pytest.raises(ValueError, match="capacity 3"):
        replay_add(buffer, _batch(np.arange(4.0)))


def test_replay_sample_draws_only_valid_items():
    buffer = replay_init(_example(), capacity=8)
    buffer = replay_add(buffer, _batch(np.array([101.0, 202.0, 303.0])))
    sample = jax.jit(replay_sample, static_argnums=2)(buffer, jax.random.PRNGKey(0), 256)
    assert sample.reward.shape == (256,) and sample.obs.shape == (256, OBS_DIM)
    drawn = np.asarray(sample.reward)
    assert set(drawn.tolist()) == {101.0, 202.0, 303.0}, "every valid item drawn, nothing else"
    # Fields of a sampled item stay together.
    np.testing.assert_array_equal(np.asarray(sample.obs[:, 0]), drawn)
    np.testing.assert_array_equal(np.asarray(sample.next_obs[:, 0]), drawn + 0.5)


def test_replay_keeps_discrete_action_dtype():
    example = _example().replace(action=jnp.zeros((), jnp.int32))
    buffer = replay_init(example, capacity=4)
    batch = _batch(np.arange(2.0)).replace(action=jnp.array([3, 1], jnp.int32))
    buffer = replay_add(buffer, batch)
    assert buffer.data.action.dtype == jnp.int32
    np.testing.assert_array_equal(np.asarray(buffer.data.action), [3, 1, 0, 0])


def test_replay_runs_under_jit_and_vmap():
    single = replay_init(_example(), capacity=6)
    buffers = jax.tree.map(lambda x: jnp.stack([x, x]), single)
    # Different fill levels per buffer: buffer 0 gets 5 items, buffer 1 gets 5 and wraps later.
    first = jax.tree.map(lambda a, b: jnp.stack([a, b]), _batch(np.arange(5.0)), _batch(np.arange(5.0) + 10))
    second = jax.tree.map(
        lambda a, b: jnp.stack([a, b]), _batch(np.arange(5.0, 10)), _batch(np.arange(15.0, 20))
    )
    add = jax.jit(jax.vmap(replay_add))
    buffers = add(add(buffers, first), second)
    np.testing.assert_array_equal(np.asarray(buffers.position), [4, 4])
    np.testing.assert_array_equal(np.asarray(buffers.size), [6, 6])
    np.testing.assert_array_equal(np.asarray(buffers.data.reward[0]), [6, 7, 8, 9, 4, 5])
    np.testing.assert_array_equal(np.asarray(buffers.data.reward[1]), [16, 17, 18, 19, 14, 15])

    sample = jax.jit(jax.vmap(replay_sample, in_axes=(0, 0, None)), static_argnums=2)
    keys = jax.random.split(jax.random.PRNGKey(1), 2)
    drawn = sample(buffers, keys, 16)
    assert drawn.obs.shape == (2, 16, OBS_DIM)
    assert set(np.asarray(drawn.reward[0]).tolist()) <= {4, 5, 6, 7, 8, 9}
    assert set(np.asarray(drawn.reward[1]).tolist()) <= {14, 15, 16, 17, 18, 19}
    # vmap agrees with running each buffer on its own.
    for i in range(2):
        one = jax.tree.map(lambda x, i=i: x[i], buffers)
        np.testing.assert_array_equal(
            np.asarray(replay_sample(one, keys[i], 16).reward), np.asarray(drawn.reward[i])
        )


def _state(obs, reward, done, truncation, final_obs) -> State:
    info = {
        "truncation": jnp.asarray(truncation, jnp.float32),
        "final_obs": jnp.asarray(final_obs, jnp.float32),
    }
    return State(
        data=None,
        obs=jnp.asarray(obs, jnp.float32),
        reward=jnp.asarray(reward, jnp.float32),
        done=jnp.asarray(done, jnp.float32),
        info=info,
    )


def test_transition_uses_final_obs_and_true_terminations():
    B = 3
    before = _state(
        np.full((B, OBS_DIM), 1.0), np.zeros(B), np.zeros(B), np.zeros(B), np.full((B, OBS_DIM), 1.0)
    )
    # Env 0 runs on, env 1 is truncated (time limit), env 2 terminates; the last two were reset.
    reset_obs = np.full((B, OBS_DIM), -7.0)
    final_obs = np.arange(B * OBS_DIM, dtype=np.float32).reshape(B, OBS_DIM)
    after = _state(reset_obs, [0.5, 1.5, 2.5], [0.0, 1.0, 1.0], [0.0, 1.0, 0.0], final_obs)
    action = jnp.arange(B * ACT_DIM, dtype=jnp.float32).reshape(B, ACT_DIM)

    tr = jax.jit(transition)(before, action, after)
    np.testing.assert_array_equal(np.asarray(tr.obs), np.asarray(before.obs))
    np.testing.assert_array_equal(np.asarray(tr.action), np.asarray(action))
    np.testing.assert_array_equal(np.asarray(tr.reward), [0.5, 1.5, 2.5])
    np.testing.assert_array_equal(np.asarray(tr.terminal), [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(np.asarray(tr.next_obs), final_obs)
    assert tr.terminal.dtype == jnp.float32 and tr.next_obs.dtype == jnp.float32


def test_polyak_arithmetic():
    target = {"w": jnp.array([[1.0, 2.0], [3.0, 4.0]]), "b": (jnp.array([10.0]),)}
    online = {"w": jnp.array([[5.0, 6.0], [7.0, 8.0]]), "b": (jnp.array([-10.0]),)}
    update = jax.jit(polyak)
    same = update(target, online, 0.0)
    copied = update(target, online, 1.0)
    soft = update(target, online, 0.005)
    for got, want in [(same, target), (copied, online)]:
        jax.tree.map(lambda g, w: np.testing.assert_array_equal(np.asarray(g), np.asarray(w)), got, want)
    np.testing.assert_allclose(
        np.asarray(soft["w"]),
        0.995 * np.array([[1, 2], [3, 4]]) + 0.005 * np.array([[5, 6], [7, 8]]),
        rtol=1e-6,
    )
    np.testing.assert_allclose(np.asarray(soft["b"][0]), [0.995 * 10.0 - 0.005 * 10.0], rtol=1e-6)
    assert jax.tree.structure(soft) == jax.tree.structure(target)


def test_running_stats_match_numpy_over_all_data():
    rng = np.random.default_rng(1)
    d = 4
    sizes = (16, 7, 16, 1, 12, 16, 16, 16, 16, 13)  # odd sizes too; 129 samples in all
    batches = [
        rng.normal(loc=[1.5, -2.0, 0.5, 10.0], scale=[1.0, 2.0, 0.5, 5.0], size=(n, d)).astype(np.float32)
        for n in sizes
    ]
    stats = stats_init(d)
    assert isinstance(stats, RunningStats)
    np.testing.assert_array_equal(np.asarray(stats.mean), np.zeros(d))
    np.testing.assert_array_equal(np.asarray(stats.var), np.ones(d))
    prior = float(stats.count)
    assert 0.0 < prior <= 1e-3
    update = jax.jit(stats_update)
    for batch in batches:
        stats = update(stats, batch)
    everything = np.concatenate(batches).astype(np.float64)
    n = len(everything)
    np.testing.assert_allclose(float(stats.count), n + prior, rtol=1e-6)
    # The data's own moments (the prior's weight is negligible at this size).
    np.testing.assert_allclose(np.asarray(stats.mean), everything.mean(0), rtol=1e-5)
    np.testing.assert_allclose(np.asarray(stats.var), everything.var(0), rtol=1e-5)
    # Exactly: the moments of the data pooled with the prior pseudo-sample (mean 0, var 1).
    mean = everything.sum(0) / (n + prior)
    var = (prior * (1.0 + mean**2) + ((everything - mean) ** 2).sum(0)) / (n + prior)
    np.testing.assert_allclose(np.asarray(stats.mean), mean, rtol=2e-6)
    np.testing.assert_allclose(np.asarray(stats.var), var, rtol=2e-6)


def test_normalise_standardises_and_clips():
    stats = RunningStats(mean=jnp.array([1.0, -1.0]), var=jnp.array([4.0, 0.25]), count=jnp.array(10.0))
    x = jnp.array([[3.0, -0.5], [1001.0, -1001.0]])
    z = np.asarray(jax.jit(normalise, static_argnums=2)(stats, x, 5.0))
    np.testing.assert_allclose(z[0], [1.0, 1.0], rtol=1e-6)
    np.testing.assert_array_equal(z[1], [5.0, -5.0])
    assert np.all(np.abs(np.asarray(normalise(stats, 1e6 * x))) <= 10.0)


def test_gaussian_noise_std():
    noise = np.asarray(gaussian_noise(jax.random.PRNGKey(0), (10_000,), 0.3))
    assert noise.dtype == np.float32 and noise.shape == (10_000,)
    assert abs(noise.std() - 0.3) < 0.01
    assert abs(noise.mean()) < 0.01


def _ou_run(key, x0, steps, **kw):
    def body(state, k):
        state, noise = ou_step(state, k, **kw)
        return state, noise

    return jax.lax.scan(body, OUState(x=x0), jax.random.split(key, steps))[1]


def test_ou_deterministic_for_a_key():
    state = ou_init((4, ACT_DIM))
    assert state.x.shape == (4, ACT_DIM) and not np.any(np.asarray(state.x))
    key = jax.random.PRNGKey(3)
    (s1, n1), (_, n2) = ou_step(state, key), ou_step(state, key)
    np.testing.assert_array_equal(np.asarray(n1), np.asarray(n2))
    np.testing.assert_array_equal(np.asarray(s1.x), np.asarray(n1))
    _, n3 = ou_step(state, jax.random.PRNGKey(4))
    assert not np.allclose(np.asarray(n1), np.asarray(n3))


def test_ou_mean_reverts():
    # Without noise the process decays geometrically towards mu.
    x0 = jnp.full((ACT_DIM,), 5.0)
    path = np.asarray(jax.jit(_ou_run, static_argnums=2)(jax.random.PRNGKey(0), x0, 100, sigma=0.0, mu=1.0))
    np.testing.assert_allclose(path[-1], 1.0 + 4.0 * (1 - 0.15 * 1e-2) ** 100, rtol=1e-5)
    # With noise the long-run mean is mu and the spread is about sigma / sqrt(2 theta).
    run = jax.jit(lambda k: _ou_run(k, jnp.zeros((16, ACT_DIM)), 20_000, mu=2.0))
    path = np.asarray(run(jax.random.PRNGKey(1)))[5_000:]  # after ~7.5 time constants of burn-in
    assert abs(path.mean() - 2.0) < 0.1
    assert 0.2 < path.std() < 0.55


def test_ou_reset_zeroes_only_done_rows():
    state = OUState(x=jnp.arange(1.0, 9.0).reshape(4, ACT_DIM))
    reset = jax.jit(ou_reset)(state, jnp.array([0.0, 1.0, 0.0, 1.0]))
    np.testing.assert_array_equal(np.asarray(reset.x), [[1, 2], [0, 0], [5, 6], [0, 0]])
