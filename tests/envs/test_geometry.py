"""The closed-form skin distances (`hrljax.envs.geometry`) against dense sampling along the segment.

Both distances are 1-Lipschitz in the point, so the minimum over N + 1 evenly spaced points of a
segment of length L is at most L / (2 N) above the true minimum, and never below it.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hrljax.envs import geometry as G

N = 4000


def _sampled(dist, a, b):
    t = jnp.linspace(0.0, 1.0, N + 1)[:, None, None]
    return jnp.min(dist(a[None] + t * (b - a)[None]), axis=0)


def _check(exact, sampled, length):
    exact, sampled, length = (np.asarray(x, np.float64) for x in (exact, sampled, length))
    assert np.all(exact <= sampled + 1e-5), (exact - sampled).max()
    assert np.all(exact >= sampled - length / (2 * N) - 1e-5), (sampled - exact).max()


def _segments(key, n, scale):
    k1, k2 = jax.random.split(key)
    a = jax.random.uniform(k1, (n, 3), minval=-scale, maxval=scale)
    b = a + jax.random.normal(k2, (n, 3)) * scale
    return a, b


def test_segment_box_distance_matches_sampling_outside_touching_and_through_the_box():
    a, b = _segments(jax.random.PRNGKey(0), 3000, 1.0)
    # special cases: parallel to a face, along an axis, a point, straight through, inside
    extra_a = jnp.array([[-2.0, 0.3, 0.35], [0.0, 0.0, 0.9], [0.1, 0.1, 0.1], [-2.0, 0.0, 0.0], [0.05, 0.0, 0.0],
                         [-1.0, 0.4, 0.0]])
    extra_b = jnp.array([[2.0, 0.3, 0.35], [0.0, 0.0, 2.0], [0.1, 0.1, 0.1], [2.0, 0.0, 0.0], [-0.05, 0.1, 0.0],
                         [1.0, 0.4, 0.0]])
    a, b = jnp.concatenate([a, extra_a]), jnp.concatenate([b, extra_b])
    center = jnp.array([0.0, 0.0, 0.0])
    half = jnp.array([0.4, 0.2, 0.3])
    for yaw in (0.0, 0.7):
        exact = G.segment_box_distance(a, b, center, jnp.float32(yaw), half)
        sampled = _sampled(lambda p: G.point_box_distance(p, center, jnp.float32(yaw), half), a, b)
        _check(exact, sampled, jnp.linalg.norm(b - a, axis=-1))
        assert np.any(np.asarray(exact) < 0) and np.any(np.asarray(exact) > 0)
    # through the centre along x: the deepest point is 0.2 inside (the y half size)
    assert float(G.segment_box_distance(extra_a[3], extra_b[3], center, 0.0, half)) == pytest.approx(-0.2, abs=1e-6)
    # parallel to the top face, 0.05 above it and 0.05 beside the y face
    assert float(G.segment_box_distance(extra_a[0], extra_b[0], center, 0.0, half)) == pytest.approx(
        np.hypot(0.1, 0.05), abs=1e-6)


def test_segment_segment_distance_matches_sampling_including_parallel_and_point_segments():
    a, b = _segments(jax.random.PRNGKey(1), 3000, 1.0)
    c, d = _segments(jax.random.PRNGKey(2), 3000, 1.0)
    # parallel, collinear overlapping, collinear apart, a point, two points
    a = jnp.concatenate([a, jnp.array([[0.0, 0, 0], [0.0, 0, 0], [0.0, 0, 0], [0.3, 0.2, 0], [1.0, 1, 1]])])
    b = jnp.concatenate([b, jnp.array([[1.0, 0, 0], [1.0, 0, 0], [1.0, 0, 0], [0.3, 0.2, 0], [1.0, 1, 1]])])
    c = jnp.concatenate([c, jnp.array([[0.5, 0.3, 0], [0.5, 0, 0], [2.0, 0, 0], [0.0, 0.0, 0], [0.0, 0, 0]])])
    d = jnp.concatenate([d, jnp.array([[1.5, 0.3, 0], [1.5, 0, 0], [3.0, 0, 0], [1.0, 0.0, 0], [0.0, 0, 0]])])
    exact = G.segment_segment_distance(a, b, c, d)
    sampled = _sampled(lambda p: G.point_segment_distance(p, c, d), a, b)
    _check(exact, sampled, jnp.linalg.norm(b - a, axis=-1))
    np.testing.assert_allclose(np.asarray(exact[-5:]), [0.3, 0.0, 1.0, 0.2, np.sqrt(3.0)], atol=1e-6)


def test_golden_section_search_agrees_with_the_closed_forms():
    a, b = _segments(jax.random.PRNGKey(3), 500, 1.0)
    c, d = _segments(jax.random.PRNGKey(4), 500, 1.0)
    center, half = jnp.array([0.1, 0.0, -0.1]), jnp.array([0.3, 0.2, 0.1])
    golden = G.segment_min(lambda p: G.point_box_distance(p, center, jnp.float32(0.3), half), a, b)
    np.testing.assert_allclose(golden, G.segment_box_distance(a, b, center, jnp.float32(0.3), half), atol=1e-5)
    golden = G.segment_min(lambda p: G.point_segment_distance(p, c, d), a, b)
    np.testing.assert_allclose(golden, G.segment_segment_distance(a, b, c, d), atol=1e-5)
