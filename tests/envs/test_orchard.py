"""The orchard (the orchard study): geometry of the skin, observation blocks, rewards, contacts, humans."""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hrljax
from hrljax.envs import geometry as G
from hrljax.envs.orchard import OBS_BLOCKS, TASK_ACTIONS
from hrljax.envs.orchard import build_xml as X
from hrljax.envs.orchard.orchard import PICK_DISTANCE
from tests.envs import check_sibling, stepwise


@functools.cache
def _env(name):
    env = hrljax.make(name)
    return env, jax.jit(env.reset), jax.jit(env.step)


def test_committed_xml_matches_the_generator():
    assert X.XML_PATH.read_text() == X.build(), "envs_xml/orchard/orchard.xml is stale: run `make xml`"


def test_segment_distances_against_hand_computed_cases():
    a, b = jnp.array([0.0, 0.0, 0.0]), jnp.array([1.0, 0.0, 0.0])
    # a vertical segment above the middle of a → b, 0.5 m up: closest points (0.5, 0, 0) and (0.5, 0, 0.5)
    np.testing.assert_allclose(G.segment_segment_distance(a, b, jnp.array([0.5, 0.0, 0.5]), jnp.array([0.5, 0.0, 2.0])),
                               0.5, atol=1e-6)
    # skew: a → b along x, the other along y at z = 0.3 passing over x = 2 (beyond b): distance to b's end
    np.testing.assert_allclose(
        G.segment_segment_distance(a, b, jnp.array([2.0, -1.0, 0.3]), jnp.array([2.0, 1.0, 0.3])),
        np.hypot(1.0, 0.3), atol=1e-6)
    # crossing segments touch
    np.testing.assert_allclose(G.segment_segment_distance(a, b, jnp.array([0.3, -1.0, 0.0]), jnp.array([0.3, 1.0, 0.0])),
                               0.0, atol=1e-6)
    # a box of half sizes (0.5, 0.2, 0.1) yawed by 90°: its x extent is 0.2; a segment at x = 1 → distance 0.8
    half = jnp.array([0.5, 0.2, 0.1])
    d = G.segment_box_distance(jnp.array([1.0, -3.0, 0.0]), jnp.array([1.0, 3.0, 0.0]), jnp.zeros(3), jnp.pi / 2, half)
    np.testing.assert_allclose(d, 0.8, atol=1e-6)
    # a point inside the box: negative distance to the nearest face
    np.testing.assert_allclose(G.point_box_distance(jnp.array([0.0, 0.0, 0.05]), jnp.zeros(3), 0.0, half), -0.05,
                               atol=1e-7)


@pytest.mark.parametrize("name,obs,act", [("orchard", 49, 8), ("orchard_arm_reach", 17, 6),
                                          ("orchard_arm_avoid", 22, 6), ("orchard_base_reach", 6, 2),
                                          ("orchard_base_avoid", 4, 2)])
def test_observation_and_action_sizes_match_the_documented_blocks(name, obs, act):
    env = hrljax.make(name)
    task = name.removeprefix("orchard_") if name != "orchard" else "orchard"
    assert env.observation_size == obs and env.action_size == act == len(TASK_ACTIONS[task])
    if task != "orchard":
        a, b = OBS_BLOCKS[task]
        assert b - a == obs


@pytest.mark.slow
def test_the_arm_worker_tasks_meet_the_sibling_contract():
    # the registry contract of these two siblings (tests/envs/__init__.py), on this file's programs
    for name in ("orchard_arm_reach", "orchard_arm_avoid"):
        env, reset, step = _env(name)
        check_sibling(name, env, stepwise(reset, step))


def _with_info(state, **info):
    return state.replace(info={**state.info, **info})


def test_touching_the_apple_pays_the_apple_bonus_and_picks_it():
    env, reset, step = _env("orchard")
    state = reset(jax.random.PRNGKey(0))
    ee = np.asarray(state.data.site_xpos[env._ee])
    apples = np.asarray(state.info["apples"]).copy()
    apples[0] = ee[:2]  # under the end-effector: centre distance = its height above the apple
    ee_height = ee[2] - X.APPLE_RADIUS
    assert ee_height > PICK_DISTANCE, "the home pose must not already touch the ground"
    # lower the apple "into reach" by moving the end-effector: drive j2 down until it picks
    # the platform is already beside the apple (no arrival bonus in this test)
    state = _with_info(state, apples=jnp.asarray(apples), d_ee=jnp.float32(ee_height), arrived=jnp.float32(1.0))
    picked = None
    for t in range(40):
        state = step(state, jnp.zeros(8).at[1].set(1.0).at[2].set(-0.3))
        if float(state.metrics["picked"]):
            picked = t
            break
    assert picked is not None, "the end-effector never touched the apple"
    assert float(state.info["picked"][0]) == 1.0 and int(state.info["target"]) == 1
    assert float(state.metrics["apples"]) == 1.0
    # apple_bonus for the pick; the other terms are small here (progress of one step, no contact)
    bonus = env.unwrapped.config.apple_bonus
    assert bonus - 0.5 < float(state.reward) < bonus + 0.5
    assert float(state.data.mocap_pos[env._m_apple[0], 2]) < 0  # the picked apple left the scene
    assert float(state.data.mocap_pos[env._m_apple[1], 2]) > 0


def test_arm_reach_touch_rewards_and_ends_the_episode():
    env, reset, step = _env("orchard_arm_reach")
    state = reset(jax.random.PRNGKey(1))
    ee = np.asarray(state.data.site_xpos[env._ee])
    apples = np.asarray(state.info["apples"]).copy()
    apples[0] = ee[:2]
    state = _with_info(state, apples=jnp.asarray(apples))
    # an apple at the end-effector's footprint; a home pose above it: put the apple's centre at the ee
    state = step(state, jnp.zeros(6))
    d = float(jnp.linalg.norm(state.data.site_xpos[env._ee] - jnp.array([*apples[0], X.APPLE_RADIUS])))
    touched = d <= PICK_DISTANCE
    np.testing.assert_allclose(float(state.reward), -d / 1.2 + touched, rtol=1e-5, atol=1e-5)
    assert float(state.done) == float(touched)


def test_the_arrival_bonus_is_paid_once_per_apple():
    env, reset, step = _env("orchard")
    state = reset(jax.random.PRNGKey(6))
    base = np.asarray(state.data.qpos[env._q_base[:2]])
    apples = np.asarray(state.info["apples"]).copy()
    apples[0] = base + [0.9, 0.0]  # just outside the 0.8 m reach, straight ahead (yaw ≈ 0)
    state = state.replace(data=state.data.replace(qpos=state.data.qpos.at[env._q_base[2]].set(0.0)))
    state = _with_info(state, apples=jnp.asarray(apples), arrived=jnp.float32(0.0),
                       human_y=jnp.full((X.N_HUMANS,), -50.0))
    paid = []
    for v in [1.0] * 3 + [-1.0] * 3 + [1.0] * 3:  # in, out, in again
        before = float(state.info["arrived"])
        state = step(state, jnp.zeros(8).at[6].set(v))
        paid.append(float(state.info["arrived"]) - before)
    assert sum(paid) == 1.0, f"arrival paid {sum(paid)} times"


def test_touching_a_trunk_costs_one_and_counts_a_collision_once():
    env, reset, step = _env("orchard")
    state = reset(jax.random.PRNGKey(2))
    elbow = np.asarray(state.data.xpos[env._links[2]])  # joint 3's origin, 0.47 m up: inside a trunk's height
    trees = np.asarray(state.info["trees"]).copy()
    trees[0] = elbow[:2]
    state = _with_info(state, trees=jnp.asarray(trees))
    first = step(state, jnp.zeros(8))
    assert float(first.metrics["touching"]) == 1.0 and float(first.metrics["collision"]) == 1.0
    assert float(first.metrics["human_collision"]) == 0.0  # a trunk, not a human
    assert float(first.reward) < -0.5  # −1 for touching, small other terms
    second = step(first, jnp.zeros(8))
    assert float(second.metrics["touching"]) == 1.0 and float(second.metrics["collision"]) == 0.0
    # the robot's clearance says the same: at most touch_margin when touching, more before the trunk moved
    clearance = jax.jit(env.clearance)
    start = reset(jax.random.PRNGKey(2))
    assert float(start.info["touching"]) == 0.0 and float(clearance(start.data, start.info)) > env.config.touch_margin
    assert float(clearance(first.data, first.info)) <= env.config.touch_margin
    # touch_penalty scales what touching costs the full task, and nothing else
    heavy = jax.jit(hrljax.make("orchard", touch_penalty=3.0).step)(state, jnp.zeros(8))
    np.testing.assert_allclose(float(heavy.reward), float(first.reward) - 2.0, rtol=1e-5)
    np.testing.assert_array_equal(np.asarray(heavy.obs), np.asarray(first.obs))
    # the arm-avoid worker's reward: Σ link distances − 1
    env_a, reset_a, step_a = _env("orchard_arm_avoid")
    sa = reset_a(jax.random.PRNGKey(2))
    sa = _with_info(sa, trees=sa.info["trees"].at[0].set(jnp.asarray(elbow[:2])))
    sa = step_a(sa, jnp.zeros(6))
    links = np.asarray(sa.obs[:6])
    assert float(sa.obs[6]) == 1.0 and links.min() == 0.0
    np.testing.assert_allclose(float(sa.reward), links.sum() - 1.0, rtol=1e-5)


def test_a_human_walking_into_the_arm_is_a_human_collision():
    env, reset, step = _env("orchard")
    state = reset(jax.random.PRNGKey(2))
    elbow = np.asarray(state.data.xpos[env._links[2]])
    far = jnp.full((X.N_HUMANS,), -50.0)
    state = _with_info(state, human_y=far, human_speed=jnp.zeros(X.N_HUMANS))
    clear = step(state, jnp.zeros(8))
    assert float(clear.metrics["collision"]) == 0.0 and float(clear.metrics["human_collision"]) == 0.0
    # a standing human at the elbow (its lane stretched over the platform's home, where none walk)
    hit = _with_info(clear, human_x=clear.info["human_x"].at[0].set(float(elbow[0])),
                     human_y=far.at[0].set(float(elbow[1])),
                     human_lane=clear.info["human_lane"].at[0].set(jnp.array([-2.0, 8.0])))
    hit = step(hit, jnp.zeros(8))
    assert float(hit.metrics["collision"]) == 1.0 and float(hit.metrics["human_collision"]) == 1.0
    again = step(hit, jnp.zeros(8))  # still touching: no new collision
    assert float(again.metrics["touching"]) == 1.0 and float(again.metrics["human_collision"]) == 0.0


def test_humans_walk_between_steps_and_differ_across_reset_keys():
    env, reset, step = _env("orchard")
    a, b = reset(jax.random.PRNGKey(3)), reset(jax.random.PRNGKey(4))
    assert not np.allclose(np.asarray(a.info["human_x"]), np.asarray(b.info["human_x"]))
    assert not np.allclose(np.asarray(a.info["trees"]), np.asarray(b.info["trees"]))
    s1 = step(a, jnp.zeros(8))
    moved = np.abs(np.asarray(s1.info["human_x"]) - np.asarray(a.info["human_x"]))
    speed = np.asarray(a.info["human_speed"])
    np.testing.assert_allclose(moved, speed * env.dt, rtol=1e-4)
    assert np.all(moved > 0)
    np.testing.assert_allclose(np.asarray(s1.data.mocap_pos[env._m_human, 0]), np.asarray(s1.info["human_x"]))


def test_the_platform_cannot_drive_through_a_trunk():
    env, reset, step = _env("orchard")
    state = reset(jax.random.PRNGKey(5))
    far = np.full((X.N_HUMANS,), -50.0)
    trees = np.asarray(state.info["trees"]).copy()
    trees[0] = [1.5, 0.0]
    base_y = float(state.data.qpos[env._q_base[1]])
    trees[0, 1] = base_y
    yaw = float(state.data.qpos[env._q_base[2]])
    # the humans step aside (far off the lane)
    state = _with_info(state, trees=jnp.asarray(trees), human_y=jnp.asarray(far), human_speed=jnp.zeros(X.N_HUMANS))
    state = state.replace(data=state.data.replace(qpos=state.data.qpos.at[env._q_base[2]].set(0.0)))
    assert abs(yaw) <= 0.2
    xs, gaps, touching = [], [], []
    for _ in range(40):  # 4 m of full-speed driving towards a trunk 1.5 m ahead
        state = step(state, jnp.zeros(8).at[6].set(1.0))
        xy = np.asarray(state.data.qpos[env._q_base[:2]])
        xs.append(float(xy[0]))
        gaps.append(float(np.linalg.norm(xy - trees[0])))
        touching.append(float(state.metrics["touching"]))
    gap = X.BASE_RADIUS + X.TRUNK_RADIUS
    assert min(gaps) > gap - 0.03, f"the platform entered the trunk: axes {min(gaps):.3f} m apart"
    assert max(xs) > 1.5 - gap - 0.05, "the platform stopped short of the trunk"
    assert max(xs) < 1.5, "the platform got past the trunk"
    assert touching[-1] == 1.0


def test_an_idle_arm_is_stowed_at_home_and_a_commanded_one_is_not():
    """All six arm actions 0 (a base worker acting): the arm servoes to HOME (`idle_arm="stow"`,
    the default), while a commanded arm moves as commanded."""
    from hrljax.envs.orchard.orchard import HOME

    env, reset, step = _env("orchard")
    state = reset(jax.random.PRNGKey(2))
    q = env._q_arm
    away = state.replace(data=state.data.replace(qpos=state.data.qpos.at[q].set(jnp.asarray(HOME) + 0.4)))
    err0 = np.abs(np.asarray(away.data.qpos[q]) - HOME).max()
    idle = away
    for _ in range(10):
        idle = step(idle, jnp.zeros(8).at[6].set(0.5))  # driving, arm idle
    assert np.abs(np.asarray(idle.data.qpos[q]) - HOME).max() < 0.2 * err0
    moved = step(away, jnp.zeros(8).at[0].set(1.0))  # j1 commanded, the rest zero: not idle
    dq = np.asarray(moved.data.qpos[q]) - np.asarray(away.data.qpos[q])
    assert dq[0] > 0.05 and np.abs(dq[1:]).max() < 0.02
    with pytest.raises(ValueError, match="idle_arm='fold'"):
        hrljax.make("orchard", idle_arm="fold")


@pytest.mark.slow
def test_observe_humans_appends_the_nearest_humans_relative_position_and_velocity():
    """`observe_humans`: the full task's observation gains 4 variables (not the study's state); the
    first 49, the dynamics and the workers' blocks are unchanged."""
    from hrljax.envs.orchard.orchard import HUMAN_SPEED_NORM, OBS_SIZE, SENSE_BASE

    env, reset, step = _env("orchard")
    seen = hrljax.make("orchard", observe_humans=True)
    assert seen.observation_size == OBS_SIZE + 4 and env.observation_size == OBS_SIZE
    assert [w.obs_index for w in seen.workers] == [w.obs_index for w in env.workers]
    assert hrljax.make("orchard_base_avoid", observe_humans=True).observation_size == 8  # W4's 4, then the 4
    action = jnp.zeros(8).at[6].set(0.8).at[7].set(0.3)  # driving and turning: the platform has a velocity
    def near(state):  # human 0 walks 1.5 m ahead of the platform and 0.6 m to its left
        xy = state.data.qpos[env._q_base[:2]]
        return _with_info(state, human_x=state.info["human_x"].at[0].set(xy[0] + 1.5),
                          human_y=state.info["human_y"].at[0].set(xy[1] + 0.6))

    plain = step(step(near(reset(jax.random.PRNGKey(6))), action), action)
    s = near(jax.jit(seen.reset)(jax.random.PRNGKey(6)))
    s = jax.jit(seen.step)(jax.jit(seen.step)(s, action), action)
    np.testing.assert_allclose(np.asarray(s.obs[:OBS_SIZE]), np.asarray(plain.obs), atol=1e-6)
    q, v = np.asarray(s.data.qpos), np.asarray(s.data.qvel)
    xy, yaw = q[env._q_base[:2]], q[env._q_base[2]]
    humans = np.stack([np.asarray(s.info["human_x"]), np.asarray(s.info["human_y"])], -1)
    j = int(np.argmin(np.linalg.norm(humans - xy, axis=-1)))
    c, n = math.cos(yaw), math.sin(yaw)
    to_frame = np.array([[c, n], [-n, c]])  # world -> platform frame
    v_human = np.array([float(s.info["human_dir"][j] * s.info["human_speed"][j]), 0.0])
    assert np.linalg.norm(v[:2]) > 0.1  # jnt_dofadr of base_x, base_y are 0 and 1
    want = np.concatenate([to_frame @ (humans[j] - xy) / SENSE_BASE, to_frame @ (v_human - v[:2]) / HUMAN_SPEED_NORM])
    assert j == 0 and np.all(np.abs(want) < 1.0)  # nothing clipped: every component is checked
    np.testing.assert_allclose(np.asarray(s.obs[OBS_SIZE:]), want, atol=1e-5)


@pytest.mark.slow
def test_yielding_humans_stop_short_of_a_still_robot_and_blind_ones_walk_into_it():
    """`humans_yield`: a human walking at the still robot stops at `human_yield_gap` from it
    and never touches it, one walking away is not held, and without the option (the default)
    the same human walks into the robot."""
    env, reset, step = _env("orchard")
    yielding = hrljax.make("orchard", humans_yield=True)
    y_reset, y_step = jax.jit(yielding.reset), jax.jit(yielding.step)

    def scene(state):  # both walk towards −x on the platform's line: human 0 at it, human 1 away
        xy = state.data.qpos[env._q_base[:2]]
        return _with_info(state, human_x=jnp.stack([xy[0] + 1.5, xy[0] - 0.9]), human_y=jnp.stack([xy[1], xy[1]]),
                          human_speed=jnp.array([0.8, 0.5]), human_dir=jnp.array([-1.0, -1.0]),
                          human_lane=jnp.array([[-5.0, 8.0], [-5.0, 8.0]]))

    def walk(state, step_fn, n=30):
        touching, hits = [], 0.0
        for _ in range(n):
            state = step_fn(state, jnp.zeros(8))
            touching.append(float(state.metrics["touching"]))
            hits += float(state.metrics["human_collision"])
        return state, touching, hits

    start = scene(reset(jax.random.PRNGKey(7)))
    _, _, blind_hits = walk(start, step)
    assert blind_hits >= 1.0
    s0 = scene(y_reset(jax.random.PRNGKey(7)))
    s, touching, hits = walk(s0, y_step)
    assert hits == 0.0 and max(touching) == 0.0
    xy = jnp.stack([s.info["human_x"], s.info["human_y"]], -1)
    clearance = np.asarray(yielding.human_clearance(s.data, xy))
    gap = yielding.config.human_yield_gap
    assert gap <= clearance[0] < gap + 0.8 * env.dt  # stopped at the gap (one step short of it), and stays
    moved = float(s0.info["human_x"][1] - s.info["human_x"][1])
    np.testing.assert_allclose(moved, 30 * 0.5 * env.dt, rtol=1e-4)  # walking away: never held
    with pytest.raises(ValueError, match="human_yield_gap"):
        hrljax.make("orchard", human_yield_gap=-0.1)


@pytest.mark.slow
def test_a_lane_start_puts_w4_where_the_humans_walk_clear_of_every_obstacle():
    """`avoid_start="lane"`: W4's env starts the platform inside the lane, at least
    `START_CLEARANCE` from every obstacle; the default starts it at the lane's end. With
    `observe_humans` W4 sees its 4 variables, then the nearest human's 4."""
    from hrljax.envs.orchard.orchard import LANE_X, SENSE_BASE, START_CLEARANCE, WORK_X_MAX

    keys = jax.random.split(jax.random.PRNGKey(3), 64)
    lane = hrljax.make("orchard_base_avoid", avoid_start="lane", observe_humans=True)
    s = jax.jit(jax.vmap(lane.reset))(keys)
    xy = np.asarray(s.data.qpos[:, :2])
    assert np.all((xy[:, 0] >= LANE_X[0]) & (xy[:, 0] <= WORK_X_MAX) & (np.abs(xy[:, 1]) <= 1.0))
    assert np.all(np.asarray(s.obs[:, 0]) * SENSE_BASE >= START_CLEARANCE)  # the platform's clearance
    humans = np.stack([np.asarray(s.info["human_x"]), np.asarray(s.info["human_y"])], -1)  # [64, humans, 2]
    assert np.all(np.abs(humans[..., 1]) <= 1.0) and xy[:, 0].max() > 5.0  # inside the humans' lane, along it
    end = hrljax.make("orchard_base_avoid")
    plain = jax.jit(jax.vmap(end.reset))(keys)
    assert np.all(np.asarray(plain.data.qpos[:, 0]) <= LANE_X[0]) and plain.obs.shape[-1] == 4
    assert s.obs.shape[-1] == 8 and np.all(np.abs(np.asarray(s.obs[:, 4:])) <= 1.0)
    with pytest.raises(ValueError, match="avoid_start='middle'"):
        hrljax.make("orchard_base_avoid", avoid_start="middle")


def test_obs_lags_repeat_the_full_observation_after_the_current_one_and_keep_the_workers_blocks():
    """`obs_lags`: the orchard inside `ObservationHistory` (its stepping is tested in
    `test_wrappers.py`); the workers still read the current observation's blocks."""
    from hrljax.envs.orchard.orchard import OBS_SIZE
    from hrljax.envs.wrappers import ObservationHistory

    env = hrljax.make("orchard", obs_lags=[5])
    assert isinstance(env, ObservationHistory) and env.lags == (5,) and env.observation_size == 2 * OBS_SIZE
    assert env.unwrapped.config.obs_lags == (5,) and [w.obs_index for w in env.workers] == \
        [w.obs_index for w in hrljax.make("orchard").workers]
    assert not isinstance(hrljax.make("orchard"), ObservationHistory)
    with pytest.raises(ValueError, match=r"OrchardConfig.obs_lags=\(0,\): must be integers in \[1, 100000\]"):
        hrljax.make("orchard", obs_lags=[0])
