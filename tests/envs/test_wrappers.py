"""Wrappers: auto-reset draws fresh starts and keeps the true final observation."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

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
    """``wrap(..., batch_size)`` resets under one batch-wide ``lax.cond`` (``pmax`` over the named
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
