"""Exact distances for robot "skins": link capsules against obstacles (the orchard arm, the Panda).

Why our own code: the arm's skin needs, every step, the distance from each of its 6 link
capsules to each of the 10 obstacles. MuJoCo computes such distances only for contact pairs it
then also resolves; 60 more pairs would make each MJX step several times slower, and MJX's
collision primitives are private API. The functions here are pure `jnp`, safe under
`jit`/`vmap`, branch-free (every case is a `where`) and exact, in closed form:

* point to segment (a capsule's axis), and signed point to oriented box: the textbook formulas;
* segment to segment: the closest points of the two lines, clamped to the segments in the order
  of Ericson, *Real-Time Collision Detection* (2005), §5.1.9, with the degenerate (point,
  parallel) cases as `where` branches;
* segment to box: in the box's frame the squared distance from `a + t (b − a)` to the box is
  a convex piecewise quadratic in `t`, with a break where a coordinate crosses a face plane
  (at most 6). On each of the (at most 7) pieces it is one quadratic, minimised in closed form;
  the least of the pieces' minima is the minimum. A segment that enters the box has signed
  distance `min_t max_i (|x_i(t)| − h_i)` (negative: the depth of its deepest point), the
  minimum of a maximum of 6 lines, found at an end or where two of the lines cross.

For any other convex shape, `segment_min` minimises a convex point distance along a
segment by golden-section search (34 sequential iterations, to 8e-8 of the segment length): the
way the two functions above were first computed. The closed forms give the same values
(`tests/envs/test_geometry.py`) and are 8× (segment–box) and 30× (segment–segment) faster at
[1024, 9] segments on 2 CPU cores (`python -m experiments.bench_geometry` →
`benchmarks/geometry.json`).

Capsule-to-capsule distance is then the segment distance minus both radii (negative:
penetration depth, approximately), capsule-to-box the segment-to-box signed distance minus the
capsule's radius.

Shapes: `[..., 3]` points in metres; functions broadcast over leading axes.
"""

from __future__ import annotations

import functools
import itertools
import math

import jax
import jax.numpy as jnp

_EPS = 1e-12
"""Squared lengths [m²] below this count as zero (a segment that is a point)."""
GOLDEN_ITERS = 34
"""Golden-section iterations in `segment_min` (bracket 0.618^34 ≈ 8e-8 of the segment)."""
_INV_PHI = (math.sqrt(5.0) - 1.0) / 2.0


def _dot(x: jax.Array, y: jax.Array) -> jax.Array:
    return jnp.sum(x * y, -1)


def point_segment_distance(p: jax.Array, a: jax.Array, b: jax.Array) -> jax.Array:
    """Distance [m] from points `p` [..., 3] to the segments `a → b` [..., 3]; shape [...]."""
    ab = b - a
    t = jnp.clip(_dot(p - a, ab) / jnp.maximum(_dot(ab, ab), _EPS), 0.0, 1.0)
    return jnp.linalg.norm(p - (a + t[..., None] * ab), axis=-1)


def _box_frame(p: jax.Array, center: jax.Array, yaw: jax.Array) -> jax.Array:
    """`p` [..., 3] in the frame of a box centred at `center` and turned by `yaw` about z."""
    d = p - center
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    return jnp.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1], d[..., 2]], -1)


def point_box_distance(p: jax.Array, center: jax.Array, yaw: jax.Array, half: jax.Array) -> jax.Array:
    """Signed distance [m] from `p` [..., 3] to a box rotated by `yaw` [...] [rad] about z,
    centred at `center` [..., 3] with half sizes `half` [..., 3]; negative inside."""
    q = jnp.abs(_box_frame(p, center, yaw)) - half
    outside = jnp.linalg.norm(jnp.maximum(q, 0.0), axis=-1)
    inside = jnp.minimum(jnp.max(q, axis=-1), 0.0)
    return outside + inside


def segment_min(dist, a: jax.Array, b: jax.Array, iters: int = GOLDEN_ITERS) -> jax.Array:
    """`min_t dist(a + t (b − a))` over `t ∈ [0, 1]` for a convex `dist(points [..., 3]) -> [...]`.

    Golden-section search with a fixed number of iterations (so it traces to a fixed program),
    then the best of the bracket's midpoint and the two endpoints. Exact to the bracket for a
    convex `dist`, but `iters` sequential steps: use a closed form where there is one.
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
    """Distance [m] between segments `a → b` and `c → d` (all [..., 3]); shape [...]."""
    u, v, w = b - a, d - c, a - c
    uu, vv, uv, uw, vw = _dot(u, u), _dot(v, v), _dot(u, v), _dot(u, w), _dot(v, w)
    point_u, point_v = uu <= _EPS, vv <= _EPS
    denom = uu * vv - uv * uv  # >= 0; 0 when parallel
    # s on a → b for the closest points of the two lines (s = 0 when parallel), clamped ...
    s = jnp.where(denom > _EPS * uu * vv, jnp.clip((uv * vw - vv * uw) / jnp.where(denom > 0, denom, 1.0), 0, 1), 0.0)
    # ... then t on c → d for that s, and s again for a clamped t
    t = (uv * s + vw) / jnp.where(point_v, 1.0, vv)
    t_clamped = jnp.clip(t, 0.0, 1.0)
    s = jnp.where(t == t_clamped, s, jnp.clip((uv * t_clamped - uw) / jnp.where(point_u, 1.0, uu), 0.0, 1.0))
    t = t_clamped
    # degenerate segments: a point against the other segment
    s = jnp.where(point_u, 0.0, jnp.where(point_v, jnp.clip(-uw / jnp.where(point_u, 1.0, uu), 0.0, 1.0), s))
    t = jnp.where(point_v, 0.0, jnp.where(point_u, jnp.clip(vw / jnp.where(point_v, 1.0, vv), 0.0, 1.0), t))
    return jnp.linalg.norm(w + s[..., None] * u - t[..., None] * v, axis=-1)


def _sorted(cols: list[jax.Array]) -> list[jax.Array]:
    """The arrays `cols` sorted elementwise, by an odd–even transposition network of
    `min`/`max` (`len(cols)` rounds), which fuses into one elementwise loop."""
    cols = list(cols)
    for r in range(len(cols)):
        for i in range(r % 2, len(cols) - 1, 2):
            cols[i], cols[i + 1] = jnp.minimum(cols[i], cols[i + 1]), jnp.maximum(cols[i], cols[i + 1])
    return cols


def segment_box_distance(a: jax.Array, b: jax.Array, center: jax.Array, yaw: jax.Array,
                         half: jax.Array) -> jax.Array:
    """Signed distance [m] from the segment `a → b` [..., 3] to a box turned by `yaw` about z
    (see `point_box_distance`): the minimum over the segment's points; shape [...].

    Written coordinate by coordinate, as lists of `[...]`-shaped arrays rather than arrays
    with small trailing axes (pieces × coordinates): XLA on CPU then fuses it into a few
    elementwise loops over the batch; the array form ran 10× slower.
    """
    start, end = _box_frame(a, center, yaw), _box_frame(b, center, yaw)
    shape = jnp.broadcast_shapes(start.shape, end.shape, jnp.shape(half))[:-1]
    x0 = [jnp.broadcast_to(start[..., i], shape) for i in range(3)]  # the segment x0 + t u, t in [0, 1]
    u = [jnp.broadcast_to(end[..., i] - start[..., i], shape) for i in range(3)]
    h = [jnp.broadcast_to(jnp.asarray(half)[..., i], shape) for i in range(3)]
    zero, one = jnp.zeros(shape), jnp.ones(shape)
    moving = [jnp.abs(ui) > _EPS for ui in u]
    safe_u = [jnp.where(m, ui, 1.0) for m, ui in zip(moving, u)]

    # outside: the squared distance is a quadratic between the breaks where x_i(t) = ±h_i
    breaks = [jnp.clip(jnp.where(m, (sign * hi - xi) / su, 0.0), 0.0, 1.0)
              for m, xi, hi, su in zip(moving, x0, h, safe_u) for sign in (1.0, -1.0)]
    ends = [zero] + _sorted(breaks) + [one]
    best = None
    for lo, hi_t in zip(ends[:-1], ends[1:]):  # one piece: which coordinates are out, on which side
        mid = 0.5 * (lo + hi_t)
        uu, cu = zero, zero
        for xi, ui, hi in zip(x0, u, h):
            at = xi + mid * ui
            above, below = at > hi, at < -hi
            face = jnp.where(above, hi, -hi)  # the face plane it is out past, if out
            uu = uu + jnp.where(above | below, ui * ui, 0.0)
            cu = cu + jnp.where(above | below, (xi - face) * ui, 0.0)
        t = jnp.clip(-cu / jnp.where(uu > _EPS, uu, 1.0), lo, hi_t)
        gap2 = sum(jnp.maximum(jnp.abs(xi + t * ui) - hi, 0.0) ** 2 for xi, ui, hi in zip(x0, u, h))
        best = gap2 if best is None else jnp.minimum(best, gap2)
    outside = jnp.sqrt(best)

    # inside: g(t) = max of the 6 lines ±(x0_i + t u_i) − h_i; its minimum is at an end or a crossing
    slope = u + [-ui for ui in u]
    offset = [xi - hi for xi, hi in zip(x0, h)] + [-xi - hi for xi, hi in zip(x0, h)]
    candidates = [zero, one]
    for i, j in itertools.combinations(range(6), 2):
        ds = slope[i] - slope[j]
        ok = jnp.abs(ds) > _EPS
        candidates.append(jnp.clip(jnp.where(ok, (offset[j] - offset[i]) / jnp.where(ok, ds, 1.0), 0.0), 0.0, 1.0))
    deepest = None
    for t in candidates:
        g = functools.reduce(jnp.maximum, [o + t * sl for o, sl in zip(offset, slope)])
        deepest = g if deepest is None else jnp.minimum(deepest, g)
    return jnp.where(deepest > 0.0, outside, deepest)  # deepest > 0 exactly when the segment misses
