"""Exact distances for robot "skins": link capsules against obstacles (the orchard arm, the Panda).

Why our own code: the arm's skin needs, every step, the distance from each of its 6 link
capsules to each of the 10 obstacles. MuJoCo computes such distances only for contact pairs it
then also resolves; 60 more pairs would make each MJX step several times slower, and MJX's
collision primitives are private API. The functions here are a few lines of pure ``jnp``, safe
under ``jit``/``vmap``, and exact:

* the distance from a point to a segment (a capsule's axis) and the signed distance from a point
  to an oriented box have closed forms;
* the distance from a *segment* ``a + t (b − a)``, ``t ∈ [0, 1]``, to a convex set is a convex
  function of ``t`` (distance to a convex set is convex, composed with an affine map), so a
  golden-section search over ``t`` converges to the minimum; :data:`GOLDEN_ITERS` iterations
  shrink the bracket to 0.618^n ≈ 1e-7 of the segment length — below 1e-7 m for a 1 m link.

Capsule-to-capsule distance is then the segment-to-axis distance minus both radii (negative:
penetration depth, approximately), capsule-to-box the segment-to-box signed distance minus the
capsule's radius.

Shapes: ``[..., 3]`` points in metres; functions broadcast over leading axes.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

GOLDEN_ITERS = 34
"""Golden-section iterations per segment distance (bracket 0.618^34 ≈ 8e-8 of the segment)."""
_INV_PHI = (math.sqrt(5.0) - 1.0) / 2.0


def point_segment_distance(p: jax.Array, a: jax.Array, b: jax.Array) -> jax.Array:
    """Distance [m] from points ``p`` [..., 3] to the segments ``a → b`` [..., 3]; shape [...]."""
    ab = b - a
    t = jnp.clip(jnp.sum((p - a) * ab, -1) / jnp.maximum(jnp.sum(ab * ab, -1), 1e-12), 0.0, 1.0)
    return jnp.linalg.norm(p - (a + t[..., None] * ab), axis=-1)


def point_box_distance(p: jax.Array, center: jax.Array, yaw: jax.Array, half: jax.Array) -> jax.Array:
    """Signed distance [m] from ``p`` [..., 3] to a box rotated by ``yaw`` [...] [rad] about z,
    centred at ``center`` [..., 3] with half sizes ``half`` [..., 3]; negative inside."""
    d = p - center
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    local = jnp.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1], d[..., 2]], -1)
    q = jnp.abs(local) - half
    outside = jnp.linalg.norm(jnp.maximum(q, 0.0), axis=-1)
    inside = jnp.minimum(jnp.max(q, axis=-1), 0.0)
    return outside + inside


def segment_min(dist, a: jax.Array, b: jax.Array, iters: int = GOLDEN_ITERS) -> jax.Array:
    """``min_t dist(a + t (b − a))`` over ``t ∈ [0, 1]`` for a convex ``dist(points [..., 3]) -> [...]``.

    Golden-section search with a fixed number of iterations (so it traces to a fixed program),
    then the best of the bracket's midpoint and the two endpoints.
    """
    at = lambda t: dist(a + t[..., None] * (b - a))  # noqa: E731
    shape = jax.eval_shape(lambda: dist(jnp.broadcast_to(a, jnp.broadcast_shapes(a.shape, b.shape)))).shape
    lo, hi = jnp.zeros(shape), jnp.ones(shape)

    def body(_, bracket):
        lo, hi = bracket
        x1 = hi - _INV_PHI * (hi - lo)
        x2 = lo + _INV_PHI * (hi - lo)
        left = at(x1) < at(x2)
        return jnp.where(left, lo, x1), jnp.where(left, x2, hi)

    lo, hi = jax.lax.fori_loop(0, iters, body, (lo, hi))
    return jnp.minimum(at(0.5 * (lo + hi)), jnp.minimum(at(jnp.zeros(shape)), at(jnp.ones(shape))))


def segment_segment_distance(a: jax.Array, b: jax.Array, c: jax.Array, d: jax.Array) -> jax.Array:
    """Distance [m] between segments ``a → b`` and ``c → d`` (all [..., 3]); shape [...]."""
    return segment_min(lambda p: point_segment_distance(p, c, d), a, b)


def segment_box_distance(a: jax.Array, b: jax.Array, center: jax.Array, yaw: jax.Array,
                         half: jax.Array) -> jax.Array:
    """Signed distance [m] from the segment ``a → b`` to a yawed box (see :func:`point_box_distance`)."""
    return segment_min(lambda p: point_box_distance(p, center, yaw, half), a, b)
