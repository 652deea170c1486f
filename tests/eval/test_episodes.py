"""Whole-episode metrics (`hrljax.eval.episodes`): the scanned, batched rollout against a
step-by-step Python loop (sums and the recorded transitions), and the per-seed form against one
call per seed."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

import hrljax
from hrljax.eval.episodes import episode_metrics, seeds_episode_metrics


def _policy(gain, obs, key):
    """Pushes along the velocity (MountainCar's energy pumping) with a `gain` and some noise,
    so episodes end at different steps for different gains and keys."""
    return jnp.clip(gain * jnp.sign(obs[1:2]) + 0.3 * jax.random.normal(key, (1,)), -1.0, 1.0)


def test_episode_sums_equal_a_python_loop_and_seeds_equal_one_call_each():
    env = hrljax.make("mountain_car_continuous")
    key = jax.random.PRNGKey(3)
    gains = jnp.array([0.2, 1.0])  # 0.2 rarely reaches the flag in time; 1.0 does
    def record(state, action, nxt):
        return {"obs": state.obs, "action": action, "reward": nxt.reward, "done": nxt.done}

    got = jax.jit(lambda g, k: seeds_episode_metrics(env, _policy, g, k, 3, record=record))(gains, key)
    trace = got.pop("trace")
    assert got["return"].shape == (2, 3) and trace["action"].shape == (2, 3, env.episode_length, 1)
    for s, k_seed in enumerate(jax.random.split(key, 2)):
        one = jax.jit(lambda k: episode_metrics(env, lambda o, kk: _policy(gains[s], o, kk), k, 3))(k_seed)
        for name in one:
            np.testing.assert_allclose(got[name][s], one[name], rtol=1e-5, err_msg=name)
    lengths = np.asarray(got["length"])
    assert lengths.min() < env.episode_length and len(set(lengths.ravel().tolist())) > 1  # the masking matters

    # episode 0 of seed 1, step by step in Python
    k_reset, k_act = jax.random.split(jax.random.split(jax.random.split(key, 2)[1], 3)[0])
    step = jax.jit(env.step)
    state, total, t = env.reset(k_reset), 0.0, 0
    while t < env.episode_length:
        action = _policy(gains[1], state.obs, jax.random.fold_in(k_act, t))
        np.testing.assert_allclose(trace["obs"][1, 0, t], state.obs, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(trace["action"][1, 0, t], action, rtol=1e-5, atol=1e-6)
        state = step(state, action)
        np.testing.assert_allclose(trace["reward"][1, 0, t], state.reward, rtol=1e-5, atol=1e-6)
        total, t = total + float(state.reward), t + 1
        if float(state.done):
            break
    assert t == int(got["length"][1, 0])
    assert float(trace["done"][1, 0, t - 1]) == float(t < env.episode_length)  # the recorded end
    np.testing.assert_allclose(total, float(got["return"][1, 0]), rtol=1e-4)
