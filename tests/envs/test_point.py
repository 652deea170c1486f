"""Point semantics (docs/studies/hrl.md): walls, goal reward, time limit, pushing, solvable layouts, the chasm."""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hrljax.envs import wrap
from hrljax.envs.point import build_xml
from hrljax.envs.point.build_xml import POINT_RADIUS
from hrljax.envs.point.waypoints import follow_route

ROUTES = {
    "point_maze": [(3.5, 1.5), (3.5, 3.5), (1.5, 3.5)],
    # Around the block to its left side, push it right into (3, 2), then up into the goal.
    "point_push": [(1.5, 1.5), (1.5, 2.5), (2.85, 2.5), (2.5, 2.5), (2.5, 3.5)],
    # Push the block up into the chasm, cross the bridge, turn left into the goal.
    "point_fall": [(2.5, 1.5), (2.5, 3.0), (2.5, 4.5), (1.5, 4.5)],
}
BLOCK_FIRST_SKIPPED = {
    # Straight up: the block is pushed into the goal cell and seals it.
    "point_push": [(2.5, 3.5)],
    # Up the left column: a wall, and the only way up (column 2) needs the block moved.
    "point_fall": [(1.5, 2.5), (1.5, 4.5)],
}


ROUTE_STEPS = 500
"""Steps of every route run: one episode (the time limit)."""
MAX_WAYPOINTS = 5
"""Routes are padded to this many waypoints with their last one (the follower then stays on it)."""


@functools.cache
def _programs(env):
    """Jitted programs shared by every test of one env (compiling one costs 10–40 s on 2 cores):
    the bare `reset` / `step`, and the time-limited env's `reset` and route follower over
    `ROUTE_STEPS` steps and `MAX_WAYPOINTS` waypoints."""
    wrapped = wrap(env, auto_reset=False)
    follow = jax.jit(lambda state, route: follow_route(wrapped, state, route, ROUTE_STEPS))
    return dict(reset=jax.jit(env.reset), step=jax.jit(env.step), limited_reset=jax.jit(wrapped.reset),
                follow=follow)


def _start(env):
    """The time-limited env's reset at the nominal start (`start_range = 0`)."""
    params = env.default_params().replace(start_range=jnp.float32(0.0))
    return _programs(env)["limited_reset"](jax.random.PRNGKey(0), params)


def _run_route(env, route, state=None):
    """Follows `route` [(x, y)] from `state` (default `_start`) for `ROUTE_STEPS` steps."""
    assert len(route) <= MAX_WAYPOINTS
    padded = jnp.array(list(route) + [route[-1]] * (MAX_WAYPOINTS - len(route)), jnp.float32)
    return _programs(env)["follow"](_start(env) if state is None else state, padded)


@pytest.mark.parametrize("name", sorted(ROUTES))
def test_scripted_route_solves_layout_with_goal_reward(make_env, name):
    final, rec = _run_route(make_env(name), ROUTES[name])
    reward, done, goal = map(np.asarray, (rec.reward, rec.done, rec.goal))
    hit = int(np.argmax(goal > 0))
    assert goal[hit] == 1.0, f"{name}: route never reached the goal"
    assert done[hit] == 1.0 and not done[:hit].any()
    np.testing.assert_allclose(reward[hit], 99.9, rtol=1e-6)
    np.testing.assert_allclose(reward[:hit], -0.1, rtol=1e-6)
    assert float(final.info["truncation"]) == 0.0


@pytest.mark.parametrize("name", sorted(BLOCK_FIRST_SKIPPED))
def test_route_without_moving_block_first_fails(make_env, name):
    _, rec = _run_route(make_env(name), BLOCK_FIRST_SKIPPED[name])
    assert not np.asarray(rec.goal).any()


@pytest.mark.parametrize("name", sorted(BLOCK_FIRST_SKIPPED))
def test_push_moves_block(make_env, name):
    _, rec = _run_route(make_env(name), ROUTES[name])
    assert float(np.max(np.asarray(rec.block_travel))) > 0.8


def test_walls_block_motion(make_env):
    env = make_env("point_maze")
    p = _programs(env)
    state = p["reset"](jax.random.PRNGKey(0), env.default_params().replace(start_range=jnp.float32(0.0)))
    step = p["step"]
    state = step(state, jnp.array([0.0, 1.0]))  # turn +π/4 four times: face −x
    for _ in range(3):
        state = step(state, jnp.array([0.0, 1.0]))
    np.testing.assert_allclose(float(state.obs[2]), 0.5, atol=1e-6)
    for _ in range(30):  # full speed into the wall at x = 1
        state = step(state, jnp.array([1.0, 0.0]))
    x = env.layout.start[0] + float(state.obs[0])
    assert x > 1.0 + 0.8 * POINT_RADIUS, f"point passed into the wall: x = {x}"
    # Turn to face the wall below (heading −π/2) and push: y cannot drop below the wall at y = 1.
    state = step(state, jnp.array([0.0, 1.0]))
    state = step(state, jnp.array([0.0, 1.0]))
    for _ in range(30):
        state = step(state, jnp.array([1.0, 0.0]))
    y = env.layout.start[1] + float(state.obs[1])
    assert y > 1.0 + 0.8 * POINT_RADIUS


@pytest.mark.parametrize("scale", [4.0, 2.0, 7.0])
def test_free_step_moves_exactly_one_over_scale(make_env, scale):
    env = make_env("point_maze")
    p = _programs(env)
    params = env.default_params().replace(scale=jnp.float32(scale), start_range=jnp.float32(0.0))
    state = p["reset"](jax.random.PRNGKey(0), params)
    state = p["step"](state, jnp.array([1.0, 0.0]))  # facing +x, a free corridor ahead
    np.testing.assert_allclose(np.asarray(state.obs[:2]), [1.0 / scale, 0.0], atol=1e-5)
    state = p["step"](state, jnp.array([0.5, 0.0]))
    np.testing.assert_allclose(float(state.obs[0]), 1.5 / scale, atol=1e-5)


def test_turn_then_move_and_heading_wraps(make_env):
    env = make_env("point_maze")
    p = _programs(env)
    state = p["reset"](jax.random.PRNGKey(0), env.default_params().replace(start_range=jnp.float32(0.0)))
    step = p["step"]
    state = step(state, jnp.array([0.0, -1.0]))  # θ = −π/4 wraps to 7π/4
    np.testing.assert_allclose(float(state.obs[2]), 7 / 8, atol=1e-6)
    before = np.asarray(state.obs[:2])
    state = step(state, jnp.array([0.0, 1.0]))
    state = step(state, jnp.array([1.0, 1.0]))  # turns to +π/4 first, then moves along it
    moved = np.asarray(state.obs[:2]) - before
    np.testing.assert_allclose(moved, 0.25 * np.array([math.cos(math.pi / 4), math.sin(math.pi / 4)]), atol=1e-5)


def test_time_limit_truncates_at_500(make_env):
    env = make_env("point_maze")
    start = env.layout.start[:2]
    final, rec = _run_route(env, [tuple(start)])  # hold the start: the goal is never reached
    done = np.asarray(rec.done)
    assert env.episode_length == ROUTE_STEPS == 500
    assert not done[:499].any() and done[499] == 1.0
    assert float(final.info["truncation"]) == 1.0 and int(final.info["steps"]) == 500


def test_goal_ends_episode_as_termination_not_truncation(make_env):
    final, rec = _run_route(make_env("point_maze"), ROUTES["point_maze"])
    assert float(final.done) == 1.0 and float(final.info["truncation"]) == 0.0


def test_start_range_randomises_start(make_env):
    env = make_env("point_maze")
    params = env.default_params().replace(start_range=jnp.float32(0.5))
    reset = _programs(env)["reset"]
    starts = np.stack([np.asarray(reset(jax.random.PRNGKey(k), params).obs) for k in range(16)])
    assert np.all(np.abs(starts[:, :2]) <= 0.5 + 1e-6)
    assert starts[:, :2].std(axis=0).min() > 0.1
    zero = np.asarray(reset(jax.random.PRNGKey(0), params.replace(start_range=jnp.float32(0.0))).obs)
    np.testing.assert_allclose(zero, [0.0, 0.0, 0.0, 0.0], atol=1e-7)


def test_chasm_stops_point_until_filled(make_env):
    env = make_env("point_fall")
    state = _start(env)
    # Take the block out of the way (sunk but the chasm not marked filled): the empty pit must
    # still stop the point at its edge, y = 3.
    qpos = state.data.qpos.at[env._q_block_z].set(-1.0)
    state = state.replace(data=state.data.replace(qpos=qpos))
    final, rec = _run_route(env, [(2.5, 1.5), (2.5, 4.5)], state)
    y = env.layout.start[1] + np.asarray(rec.obs[:, 1])
    assert y.max() < 3.0 - 0.8 * POINT_RADIUS, f"point entered the empty chasm: y max {y.max()}"
    assert float(final.info["filled"]) == 0.0
    assert env.mj_model.nmocap == 1


def test_committed_xml_matches_generator():
    assert build_xml.main(["--check"]) == 0, "run `make xml` and commit envs_xml/point"


@pytest.mark.parametrize("block_dy, stop", [(-0.3, 0.05), (0.0, 1.05)])
def test_push_block_stops_where_it_straddles_a_wall_end(make_env, block_dy, stop):
    """The PointPush block meets walls through sphere proxies; a straddled wall end must hold.

    The point pushes the block east along row y = 2. Raised to y = 2.5 (dy = 0) it slides a full
    cell to its joint limit; lowered by 0.3 m it overlaps the top end (y = 2) of wall cell (3, 1)
    and must stop when its east face reaches x = 3, i.e. after 0.05 m.
    """
    env = make_env("point_push")
    p = _programs(env)
    state = p["reset"](jax.random.PRNGKey(0), env.default_params().replace(start_range=jnp.float32(0.0)))
    qpos = state.data.qpos.at[env._qx].set(-1.0).at[env._qy].set(1.0 + block_dy)
    qpos = qpos.at[env._q_block].set(jnp.array([0.0, block_dy]))
    state = state.replace(data=state.data.replace(qpos=qpos), info={**state.info, "heading": jnp.float32(0.0)})
    step = p["step"]
    for _ in range(25):
        state = step(state, jnp.array([1.0, 0.0]))
    moved = float(state.data.qpos[env._q_block[0]])
    assert abs(moved - stop) < 0.03, f"block moved {moved:.3f} m east, expected {stop} m"


def test_observe_block_appends_the_blocks_displacement_and_needs_a_block(make_env):
    env = make_env("point_push", observe_block=True)
    plain = make_env("point_push")
    limits = build_xml.block_limits(env.layout)
    assert env.observation_size == plain.observation_size + 2
    np.testing.assert_allclose(env.observation_bounds.low[4:], [limits["x"][0], limits["y"][0]])
    np.testing.assert_allclose(env.observation_bounds.high[4:], [limits["x"][1], limits["y"][1]])
    state = jax.jit(env.reset)(jax.random.PRNGKey(0), env.default_params())
    np.testing.assert_allclose(np.asarray(state.obs[4:]), 0.0, atol=1e-6)
    pushed = state.data.replace(qpos=state.data.qpos.at[env._q_block].set(jnp.array([0.5, -0.2])))
    obs = np.asarray(env._obs(pushed, state.info))
    np.testing.assert_allclose(obs[4:], [0.5, -0.2], rtol=1e-6)
    np.testing.assert_allclose(obs[:4], np.asarray(state.obs[:4]))
    with pytest.raises(ValueError, match="no movable block"):
        make_env("point_maze", observe_block=True)
