"""The house world: generated MJCF, lidar against analytic distances and MuJoCo's rangefinders,
the robot's limits and collisions."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
import scipy.ndimage as ndi

import hrljax
from hrljax.envs.house import build_xml as X
from hrljax.envs.house import geometry, house
from hrljax.envs.house import layout as L


@pytest.fixture(scope="module")
def env():
    return hrljax.make("house_nav", observe_full=True)


@pytest.fixture(scope="module")
def state(env):
    return jax.jit(env.reset)(jax.random.PRNGKey(0))


def test_xml_is_generated_from_build_xml():
    assert (X.XML_DIR / "house.xml").read_text() == X.build(), "envs_xml/house/house.xml is stale: run `make xml`"


def test_floor_plan_has_five_rooms_and_narrow_doors():
    assert len(L.DOORS) >= 5 and 0.55 <= L.DOOR_WIDTH <= 0.7            # ≈ 2 × 0.306 m
    free = ~geometry.occupancy(L.wall_boxes(), np.zeros((0, 3)), 0.05, L.WIDTH, L.HEIGHT)
    closed = free & ~geometry.occupancy(L.door_boxes(), np.zeros((0, 3)), 0.05, L.WIDTH, L.HEIGHT)
    _, rooms = ndi.label(closed)
    _, together = ndi.label(free)
    assert rooms >= 6 and together == 1                                  # 5 rooms + hallway, all joined


def _pose_scan(env, state, pose):
    return np.asarray(env.scan(jnp.asarray(pose, jnp.float32), state.info))


def test_lidar_equals_analytic_distances_to_a_wall_and_a_box(env, state):
    # hallway, heading +x: the walls at y = 4.7 and 3.5 (faces 4.65, 3.55) are 0.55 m left and right
    r = _pose_scan(env, state, (1.0, 4.1, 0.0))
    np.testing.assert_allclose(r[[90, 270]], [0.55, 0.55], atol=1e-5)
    # living room above the sofa (box centre y 1.3, half 0.9: top face 2.2), heading −y
    r = _pose_scan(env, state, (1.0, 2.9, -np.pi / 2))
    np.testing.assert_allclose(r[0], 0.7, atol=1e-5)
    # the other rays of that scan: +y to the hallway wall's face 3.45, −x to the outer wall's 0.05,
    # +x nothing within 3.5 m (the wall x = 5 is 3.95 m away)
    np.testing.assert_allclose(r[[180, 270, 90]], [0.55, 0.95, X.RANGE_MAX], atol=1e-5)
    assert r.min() >= house.RANGE_MIN and r.max() <= X.RANGE_MAX


def test_lidar_equals_mujoco_rangefinders(env, state):
    """The analytic cast against the C library's 360 rangefinder sensors on the same MJCF."""
    m = env.mj_model
    d = mujoco.MjData(m)
    d.mocap_pos[:] = np.asarray(state.data.mocap_pos)
    for pose in [(1.0, 4.1, 0.3), (3.0, 2.8, 2.0), (7.9, 6.0, -1.0)]:
        d.qpos[:3] = np.asarray(pose) - [*env._origin, 0.0]
        mujoco.mj_forward(m, d)
        c = np.where(d.sensordata < 0, X.RANGE_MAX, d.sensordata)
        mine = _pose_scan(env, state, pose)
        near = c > house.RANGE_MIN
        np.testing.assert_allclose(mine[near], c[near], atol=1e-4)


def test_wheel_and_acceleration_limits(env):
    v = env.command(jnp.array([0.26, 0.0]), jnp.array([1.0, 5.0]))
    half = X.WHEEL_SEPARATION / 2
    wheels = np.array([v[0] - v[1] * half, v[0] + v[1] * half])
    assert np.all(np.abs(wheels) <= house.V_MAX + 1e-6)
    assert abs(float(v[1])) <= house.ACC_LIMITS[1] * env.dt + 1e-6


def test_driving_into_a_wall_collides_and_ends_the_episode(env, state):
    step = jax.jit(env.step)
    s, hit = state, 0.0
    for _ in range(200):
        s = step(s, jnp.array([house.V_MAX, 0.0]))
        hit = max(hit, float(s.metrics["collision"]))
        if s.done:
            break
    assert s.done == 1.0 and (hit == 1.0 or s.metrics["goal"] == 1.0)
    assert np.isfinite(np.asarray(s.obs)).all() and s.obs.shape == (env.observation_size,)
    if hit:
        pose = env.pose(s.data)
        assert geometry.clearance(pose[:2], s.info["boxes"], env.walkers(s.info)) < house.ROBOT_RADIUS


def test_reset_draws_clear_starts_and_changed_worlds(env):
    params = house.HouseParams(furniture_shift=jnp.float32(0.5), door_shut=jnp.float32(0.5), walkers=jnp.float32(1))
    s = jax.jit(jax.vmap(lambda k: env.reset(k, params)))(jax.random.split(jax.random.PRNGKey(3), 8))
    clear = jax.vmap(lambda p, b, i: geometry.clearance(p, b, env.walkers(i)))(s.info["start"], s.info["boxes"], s.info)
    assert np.all(np.asarray(clear) > house.ROBOT_RADIUS)
    furn = np.asarray(s.info["boxes"][:, -len(L.FURNITURE):, :2])
    assert np.abs(furn - L.FURNITURE[:, :2]).max() > 0.1                 # furniture moved
    assert (np.asarray(s.info["boxes"][:, len(L.wall_boxes()):-len(L.FURNITURE), 0]) > 0).any()  # a door shut
    assert (np.asarray(jax.vmap(env.walkers)(s.info))[..., 0] > 0).all()  # walkers on
