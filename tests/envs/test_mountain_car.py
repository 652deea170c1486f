"""MountainCar semantics (docs/studies/mountain_car.md): Gym's step, the goal, the time limits, sweepable dynamics."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hrljax
from hrljax.envs import wrap
from hrljax.envs.classic import MountainCarData

NAMES = ["mountain_car", "mountain_car_continuous"]
LIMIT = {"mountain_car": 200, "mountain_car_continuous": 999}


def _spec_step(p, v, a, continuous):
    """docs/studies/mountain_car.md in float64 Python: returns `(p, v, reward, done)`."""
    if continuous:
        a = min(max(a, -1.0), 1.0)
        v += a * 0.0015 - 0.0025 * math.cos(3 * p)
    else:
        v += (a - 1) * 0.001 - 0.0025 * math.cos(3 * p)
    v = min(max(v, -0.07), 0.07)
    p = min(max(p + v, -1.2), 0.6)
    if p == -1.2 and v < 0:
        v = 0.0
    done = p >= (0.45 if continuous else 0.5) and v >= 0
    reward = (100.0 * done - 0.1 * a**2) if continuous else -1.0
    return p, v, reward, float(done)


def _action(env, a):
    return jnp.float32([a]) if not env.discrete_actions else jnp.int32(a)


# (p, v, action index for discrete / action value for continuous): an ordinary push, velocity
# clipped high and low, the left wall, the goal, past the goal but moving left (not done: goal
# velocity 0), and an out-of-box continuous action.
CASES = {
    "mountain_car": [(-0.5, 0.0, 2), (-1.0, 0.069, 2), (-0.3, -0.069, 0), (-1.19, -0.02, 0),
                     (0.49, 0.02, 1), (0.58, -0.01, 0), (0.1, 0.01, 0)],
    "mountain_car_continuous": [(-0.5, 0.0, 0.7), (-1.0, 0.069, 1.0), (-0.3, -0.069, -1.0),
                                (-1.19, -0.02, -1.0), (0.44, 0.02, 0.0), (0.55, -0.01, -1.0),
                                (0.1, 0.01, 3.0)],
}


@pytest.mark.parametrize("name", NAMES)
def test_step_matches_spec_formulas_including_clips_wall_and_goal(make_env, name):
    env = make_env(name)
    continuous = name.endswith("continuous")
    step = jax.jit(env.step)
    base = env.reset(jax.random.PRNGKey(0))
    hit = set()
    for p, v, a in CASES[name]:
        state = base.replace(data=MountainCarData(position=jnp.float32(p), velocity=jnp.float32(v)))
        out = step(state, _action(env, a))
        p1, v1, r1, d1 = _spec_step(p, v, a, continuous)
        np.testing.assert_allclose(np.asarray(out.obs), [p1, v1], rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(float(out.reward), r1, rtol=1e-5)
        assert float(out.done) == d1 == float(out.metrics["goal"])
        hit |= {"clip_hi"} if v1 == 0.07 else {"clip_lo"} if v1 == -0.07 else set()
        hit |= {"wall"} if p1 == -1.2 and v1 == 0.0 else set()
        hit |= {"goal"} if d1 else set()
        hit |= {"past_goal_leftwards"} if p1 >= env.goal_position and v1 < 0 else set()
    # The cases exercise every branch.
    assert hit == {"clip_hi", "clip_lo", "wall", "goal", "past_goal_leftwards"}


def _rollout(env, policy, params=None, steps=None, key=0):
    """Jitted TimeLimit rollout (no auto-reset); returns per-step obs, reward, done, goal, truncation."""
    wrapped = wrap(env, auto_reset=False)
    steps = env.episode_length if steps is None else steps

    @jax.jit
    def run(key, params):
        state = wrapped.reset(key, params)

        def body(state, _):
            state = wrapped.step(state, policy(state.obs))
            record = (state.obs, state.reward, state.done, state.metrics["goal"], state.info["truncation"])
            return state, record

        return jax.lax.scan(body, state, None, length=steps)[1]

    params = env.default_params() if params is None else params
    return [np.asarray(x) for x in run(jax.random.PRNGKey(key), params)]


def _pump(env):
    """Push in the direction of the velocity (right when at rest)."""
    if env.discrete_actions:
        return lambda obs: jnp.where(obs[1] >= 0, 2, 0).astype(jnp.int32)
    return lambda obs: jnp.where(obs[1] >= 0, 1.0, -1.0)[None]


def _no_push(env):
    return (lambda obs: jnp.int32(1)) if env.discrete_actions else (lambda obs: jnp.zeros(1))


@pytest.mark.parametrize("name", NAMES)
def test_energy_pumping_reaches_goal_within_limit(make_env, name):
    env = make_env(name)
    for key in range(3):
        obs, reward, done, goal, trunc = _rollout(env, _pump(env), key=key)
        assert goal.any(), f"{name}: pumping never reached the goal"
        hit = int(np.argmax(goal > 0))
        assert hit < LIMIT[name] - 1 and done[hit] == 1.0 and not done[:hit].any()
        assert trunc[hit] == 0.0
        assert obs[hit, 0] >= (0.45 if name.endswith("continuous") else 0.5) and obs[hit, 1] >= 0
        if name == "mountain_car":
            np.testing.assert_array_equal(reward[: hit + 1], -1.0)
        else:
            np.testing.assert_allclose(reward[hit], 99.9, rtol=1e-6)
            np.testing.assert_allclose(reward[:hit], -0.1, rtol=1e-6)


@pytest.mark.parametrize("name", NAMES)
def test_no_push_never_reaches_goal_and_time_limit_truncates(make_env, name):
    env = make_env(name)
    assert env.episode_length == LIMIT[name]
    obs, reward, done, goal, trunc = _rollout(env, _no_push(env))
    assert not goal.any() and obs[:, 0].max() < 0.0
    assert not done[:-1].any() and done[-1] == 1.0
    assert not trunc[:-1].any() and trunc[-1] == 1.0
    assert env.observation_bounds.contains(obs).all()


@pytest.mark.parametrize("name", NAMES)
def test_auto_reset_wrapper_truncates_at_limit_and_restarts(make_env, name):
    env = make_env(name)
    wrapped = wrap(env)
    policy = _no_push(env)

    @jax.jit
    def run(key):
        def body(state, _):
            state = wrapped.step(state, policy(state.obs))
            return state, (state.done, state.info["truncation"], state.info["steps"])

        return jax.lax.scan(body, wrapped.reset(key), None, length=LIMIT[name] + 1)[1]

    done, trunc, steps = map(np.asarray, run(jax.random.PRNGKey(0)))
    limit = LIMIT[name]
    assert np.flatnonzero(done).tolist() == [limit - 1]
    assert np.flatnonzero(trunc).tolist() == [limit - 1]
    assert steps[limit - 1] == 0 and steps[limit] == 1  # a fresh episode after the limit


@pytest.mark.parametrize("name", NAMES)
def test_force_sweep_changes_trajectory_without_retracing(make_env, name):
    env = make_env(name)
    wrapped = wrap(env, auto_reset=False)
    policy = _pump(env)
    traces = []

    @jax.jit
    def run(params):
        traces.append(1)
        state = wrapped.reset(jax.random.PRNGKey(0), params)

        def body(state, _):
            state = wrapped.step(state, policy(state.obs))
            return state, state.obs

        return jax.lax.scan(body, state, None, length=50)[1]

    params = env.default_params()
    base = np.asarray(run(params))
    weak = np.asarray(run(params.replace(force=params.force * 0.5)))
    flat = np.asarray(run(params.replace(gravity=jnp.float32(0.0))))
    assert len(traces) == 1
    assert not np.allclose(base, weak) and not np.allclose(base, flat)
    np.testing.assert_array_equal(base[:, 0], np.asarray(run(params))[:, 0])


def test_spaces_and_defaults():
    car, cont = hrljax.make("mountain_car"), hrljax.make("mountain_car_continuous")
    assert car.discrete_actions and car.action_size == 3
    np.testing.assert_array_equal(car.action_bounds.low, [0])
    np.testing.assert_array_equal(car.action_bounds.high, [2])
    assert not cont.discrete_actions and cont.action_size == 1
    for env in (car, cont):
        np.testing.assert_allclose(env.observation_bounds.low, [-1.2, -0.07])
        np.testing.assert_allclose(env.observation_bounds.high, [0.6, 0.07])
        assert env.default_params().gravity == np.float32(0.0025)
    assert car.default_params().force == np.float32(0.001)
    assert cont.default_params().force == np.float32(0.0015)
    starts = np.asarray(jax.vmap(car.reset)(jax.random.split(jax.random.PRNGKey(0), 256)).obs)
    assert starts[:, 0].min() >= -0.6 and starts[:, 0].max() <= -0.4 and (starts[:, 1] == 0).all()
    assert starts[:, 0].std() > 0.04  # spread over U(-0.6, -0.4), std 0.058
    custom = hrljax.make("mountain_car", episode_length=50, force=0.002)
    assert custom.episode_length == 50 and custom.default_params().force == np.float32(0.002)


@pytest.mark.parametrize("field, value", [("force", 0.0), ("gravity", -1.0), ("episode_length", 0)])
def test_bad_config_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        hrljax.make("mountain_car", **{field: value})


def test_discrete_accepts_index_or_scores():
    env = hrljax.make("mountain_car")
    state = env.reset(jax.random.PRNGKey(0))
    right = np.asarray(env.step(state, jnp.int32(2)).obs)
    for action in (2, jnp.float32(2.0), jnp.int32([2]), jnp.float32([0.1, 0.2, 0.9]), jnp.int32(7)):
        np.testing.assert_array_equal(np.asarray(env.step(state, action).obs), right)
    left = np.asarray(env.step(state, jnp.int32(0)).obs)
    assert left[1] < right[1]
    with pytest.raises(ValueError, match="shape"):
        env.step(state, jnp.zeros(4))
