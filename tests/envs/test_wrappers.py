"""Wrappers: auto-reset draws fresh starts and keeps the true final observation."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hrljax
from hrljax.envs import wrap


def test_autoreset_draws_fresh_starts_and_keeps_final_obs(make_env):
    env = make_env("point_maze")
    wrapped = wrap(env, episode_length=3)

    @jax.jit
    def run(key):
        state = wrapped.reset(key)

        def body(s, _):
            s = wrapped.step(s, jnp.array([1.0, 0.0]))
            return s, (s.obs, s.done, s.info["final_obs"], s.info["truncation"])

        return state, jax.lax.scan(body, state, None, length=9)[1]

    first, (obs, done, final_obs, trunc) = map(jax.tree.map, [np.asarray] * 2, run(jax.random.PRNGKey(0)))
    ends = np.flatnonzero(done)
    np.testing.assert_array_equal(ends, [2, 5, 8])
    np.testing.assert_array_equal(trunc[ends], 1.0)
    starts = obs[ends]  # after a done step, obs is the next episode's first observation
    assert np.all(starts[:, 3] == 0.0), "t must restart at 0"
    # Fresh random starts: they differ from each other and from the first episode's start.
    assert len({tuple(s[:3]) for s in [first.obs, *starts]}) == 4
    # The final observation is the last one of the ended episode: three steps east.
    assert np.all(final_obs[ends, 3] == 0.3)
    assert np.all(final_obs[ends, 0] > 0.5)
    not_end = np.setdiff1d(np.arange(9), ends)
    np.testing.assert_array_equal(final_obs[not_end], obs[not_end])


def test_params_survive_autoreset(make_env):
    env = make_env("mountain_car_continuous")  # the wrappers' work: a pure-JAX env compiles in seconds
    wrapped = wrap(env, episode_length=2)
    params = env.default_params().replace(gravity=jnp.float32(0.005))
    state = wrapped.reset(jax.random.PRNGKey(0), params)
    step = jax.jit(wrapped.step)
    for _ in range(5):
        state = step(state, jnp.zeros(1))
    assert float(state.info["steps"]) == 1.0  # two auto-resets happened
    assert state.params.gravity == np.float32(0.005)


def test_batched_autoreset_skips_the_reset_as_a_branch_and_matches_per_env_resets(make_env):
    """`wrap(..., batch_size)` resets under one batch-wide `lax.cond` (`pmax` over the named
    vmap axis); with episodes ending at different steps it gives exactly what per-env resets give.
    On a pure-JAX env: this is the wrappers' work, and two batched MJX programs cost ~45 s."""
    from hrljax.envs import AutoReset, TimeLimit, VmapWrapper

    env = make_env("mountain_car_continuous")
    branched = wrap(env, episode_length=3, batch_size=4)
    per_env = VmapWrapper(AutoReset(TimeLimit(env, 3), batch_axis=None), 4)
    state = branched.reset(jax.random.PRNGKey(0))
    state = state.replace(info={**state.info, "steps": jnp.array([0, 1, 2, 0], jnp.int32)})  # staggered ends
    action = jnp.tile(jnp.array([[0.5]]), (4, 1))
    assert "cond[" in str(jax.make_jaxpr(branched.step)(state, action))

    def run(stack):
        def body(s, _):
            s = stack.step(s, action)
            return s, (s.obs, s.done, s.info["final_obs"], s.data)
        return jax.jit(lambda s: jax.lax.scan(body, s, None, length=7)[1])(state)

    got, want = run(branched), run(per_env)
    assert 0 < float(got[1].sum()) < got[1].size  # some steps end some of the episodes
    for g, w in zip(jax.tree.leaves(got), jax.tree.leaves(want)):
        np.testing.assert_array_equal(np.asarray(g), np.asarray(w))


@pytest.mark.slow
def test_observation_history_repeats_past_observations_and_restarts_with_each_episode(make_env):
    """`obs_lags=(2, 3)` on PointPush: the stacked observation is the bare env's observation now
    and 2 and 3 steps back (its first one before that), over an auto-reset."""
    bare = make_env("point_push")
    lagged = make_env("point_push", obs_lags=(2, 3))
    assert lagged.name == "point_push" and lagged.observation_size == 12
    np.testing.assert_array_equal(lagged.observation_bounds.high, np.tile(bare.observation_bounds.high, 3))
    assert lagged.hierarchy.goal_dims == (0, 1) and lagged.hierarchy.manager_obs is None
    actions = jnp.array([[1.0, 0.0], [0.5, 1.0], [1.0, -0.5], [0.3, 0.2], [1.0, 0.0], [-1.0, 0.7]])

    def rollout(env):
        stack = wrap(env, episode_length=4)

        def body(s, a):
            s = stack.step(s, a)
            return s, s.obs

        return jax.lax.scan(body, stack.reset(jax.random.PRNGKey(3)), actions)[1]

    plain = np.asarray(jax.jit(lambda: rollout(bare))())
    stacked = np.asarray(jax.jit(lambda: rollout(lagged))())
    first = np.asarray(wrap(bare).reset(jax.random.PRNGKey(3)).obs)
    # the same key and actions give the same episodes; index -1 is the first episode's start
    seq = np.concatenate([first[None], plain])  # seq[i] is the obs after i steps (steps 4+ are episode 2)
    np.testing.assert_allclose(stacked[:, :4], plain, atol=1e-6)
    for i in range(1, 7):
        t = i if i < 4 else i - 4  # step within the episode (the 4th step's obs is episode 2's start)
        start = 0 if i < 4 else 4
        want = [seq[start + max(t - lag, 0)] for lag in (2, 3)]
        np.testing.assert_allclose(stacked[i - 1, 4:], np.concatenate(want), atol=1e-6, err_msg=f"step {i}")


def test_observation_history_extends_declared_views_and_rejects_bad_lags(make_env):
    from hrljax.envs.base import Hierarchy
    from hrljax.envs.wrappers import ObservationHistory, Wrapper

    class Views(Wrapper):
        @property
        def hierarchy(self):
            return Hierarchy(goal_dims=(0, 1), goal_bounds=self.env.hierarchy.goal_bounds,
                             manager_obs=(0, 1, 3), worker_obs=(2,))

    h = ObservationHistory(Views(make_env("point_maze")), (10,)).hierarchy
    assert h.manager_obs == (0, 1, 3, 4, 5, 7) and h.worker_obs == (2, 6)
    with pytest.raises(ValueError, match="lags"):
        ObservationHistory(make_env("point_maze"), (0,))
    with pytest.raises(ValueError, match="obs_lags"):
        hrljax.make("point_maze", obs_lags=[1.5])
