"""The log-odds occupancy grid: a synthetic room against a hand-built grid, the house against its
ground truth, batching, the ROS map format, odometry drift and the spec's checks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hrljax
from hrljax.envs.house import geometry
from hrljax.envs.house import layout as L
from hrljax.nav import mapping as M

# A 4 m × 3 m room at 10 cm cells: walls one cell thick on the border, a 0.5 m box inside, all
# cell-aligned, so the true grid can be written down by hand.
ROOM = M.GridSpec(width=4.0, height=3.0, resolution=0.1)
BOXES = jnp.array([(2.0, 0.05, 2.0, 0.05), (2.0, 2.95, 2.0, 0.05), (0.05, 1.5, 0.05, 1.5),
                   (3.95, 1.5, 0.05, 1.5), (2.25, 1.25, 0.25, 0.25)], jnp.float32)
POSES = jnp.array([(0.7, 0.7, 0.0), (3.3, 0.7, 1.0), (0.7, 2.3, 2.0), (3.3, 2.3, 3.0), (2.25, 0.55, 0.5),
                   (2.25, 2.4, -1.0), (1.0, 1.5, 0.2), (3.5, 1.5, 0.0)], jnp.float32)


def _scans(poses, boxes):
    return jax.vmap(lambda p: geometry.scan(p, boxes, jnp.zeros((0, 3)), 360, 0.12, 3.5))(poses)


def _hand_grid():
    g = np.zeros(ROOM.shape, bool)
    g[0, :] = g[-1, :] = g[:, 0] = g[:, -1] = True          # the walls
    g[10:15, 20:25] = True                                 # the box: x 2.0–2.5 m, y 1.0–1.5 m
    return g


@pytest.fixture(scope="module")
def room():
    return M.map_trajectory(POSES, _scans(POSES, BOXES), ROOM)


def test_room_map_equals_the_hand_built_grid(room):
    truth = _hand_grid()
    occ, seen, lo = np.asarray(M.occupied(room)), np.asarray(room.seen), np.asarray(room.logodds)
    assert ROOM.shape == (30, 40)
    assert not np.any(seen & (occ != truth)), "a seen cell disagrees with the hand-built grid"
    inside_box = np.zeros_like(truth)
    inside_box[11:14, 21:24] = True
    assert not seen[inside_box].any()                      # the box's inside is never seen
    wall = truth.copy()
    wall[[0, 0, -1, -1], [0, -1, 0, -1]] = False           # corners only a ray exactly at them sees
    assert occ[wall & ~inside_box].all()                   # every wall cell and box face is marked
    assert (lo[~truth] < 0).all()                          # every interior cell is cleared


def test_ros_format_and_probabilities(room):
    ros = np.asarray(M.to_ros(room))
    assert ros.dtype == np.int8 and set(np.unique(ros)) <= set(range(-1, 101))
    assert (ros[~np.asarray(room.seen)] == -1).all()
    assert (ros[np.asarray(M.occupied(room))] > 65).all()
    assert (ros[np.asarray(M.free_cells(room))] < 20).all()


def test_a_reading_at_range_min_updates_nothing_and_max_range_only_clears():
    pose = jnp.array([2.0, 1.5, 0.0])
    marked, cleared = M.scan_masks(pose, jnp.full(360, 0.12), ROOM)
    assert not marked.any() and not cleared.any()
    marked, cleared = M.scan_masks(pose, jnp.full(360, 3.5), ROOM)
    assert not marked.any() and cleared.sum() > 100


def test_batched_maps_equal_one_at_a_time():
    poses = jnp.stack([POSES[:4], POSES[4:]])
    scans = jnp.stack([_scans(POSES[:4], BOXES), _scans(POSES[4:], BOXES)])
    both = M.batched_maps(poses, scans, ROOM)
    for b in range(2):
        one = M.map_trajectory(poses[b], scans[b], ROOM)
        np.testing.assert_array_equal(np.asarray(both.logodds[b]), np.asarray(one.logodds))
        np.testing.assert_array_equal(np.asarray(both.seen[b]), np.asarray(one.seen))


@pytest.mark.parametrize("resolution, floor", [(0.05, 0.99), (0.2, 0.9)])
def test_house_tour_map_matches_the_ground_truth(resolution, floor):
    env = hrljax.make("house_nav")
    info = env.reset(jax.random.PRNGKey(0)).info            # the mapped house: doors open
    pts = env.candidates[np.random.default_rng(0).choice(len(env.candidates), 60, replace=False)]
    poses = jnp.asarray(np.concatenate([pts, np.zeros((len(pts), 1), np.float32)], 1))
    scans = jax.vmap(lambda p: env.scan(p, info))(poses)
    spec = M.GridSpec(resolution=resolution)
    grid = M.map_trajectory(poses, scans, spec)
    truth = geometry.occupancy(np.concatenate([L.wall_boxes(), L.FURNITURE]), np.zeros((0, 3)), resolution,
                               L.WIDTH, L.HEIGHT)
    assert float(M.iou(M.occupied(grid), jnp.asarray(truth), grid.seen)) >= floor
    assert float(grid.seen.mean()) > 0.75


def test_drift_is_zero_without_noise_and_grows_with_it():
    t = jnp.linspace(0, 2 * jnp.pi, 200)
    poses = jnp.stack([5 + 2 * jnp.cos(t), 4 + 2 * jnp.sin(t), t + jnp.pi / 2], -1)
    np.testing.assert_allclose(np.asarray(M.drifted_poses(jax.random.PRNGKey(0), poses, 0.0, 0.0)),
                               np.asarray(poses), atol=1e-4)
    keys = jax.random.split(jax.random.PRNGKey(1), 32)
    noisy = jax.vmap(lambda k: M.drifted_poses(k, poses, 0.01, 0.01))(keys)
    err = np.linalg.norm(np.asarray(noisy[:, :, :2] - poses[:, :2]), axis=-1).mean(0)
    assert err[0] == 0 and err[-1] > 5 * err[10]


@pytest.mark.parametrize("field, value", [("resolution", 0.01), ("resolution", 0.6), ("l_free", 0.1),
                                          ("range_min", 4.0), ("samples_per_cell", 0)])
def test_spec_names_the_bad_field(field, value):
    with pytest.raises(ValueError, match=field):
        M.GridSpec(**{field: value})
