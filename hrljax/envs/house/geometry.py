"""Analytic 2-D geometry of the house: lidar ray casting, the robot's collision test, ground truth.

The world seen in the lidar's plane is axis-aligned boxes `(cx, cy, hx, hy)` [m] (walls, shut
doors, furniture) and discs `(cx, cy, r)` (walkers). A ray against a box is the slab test, against
a disc a quadratic: 360 rays × ~50 shapes is one small fused array program.

Why analytic rather than MuJoCo's: the C library evaluates the MJCF's 360 `rangefinder`
sensors natively and `mjx.ray` casts them under JAX, but both test every ray against every
geom through the general geom code, and MJX's cast needs the model's kinematics first. Here
the world is known to be boxes and discs in one plane, so the closed-form cast is exact for it:
it gives the C library's rangefinder ranges to 1e-4 m (`tests/envs/test_house.py`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

EPS = 1e-9


def ray_box(origin: jax.Array, direction: jax.Array, boxes: jax.Array) -> jax.Array:
    """float32 [R, K] distance [m] along each ray to each box (inf: missed; 0 from inside).

    `origin` [2]; `direction` [R, 2] unit vectors; `boxes` [K, 4] (cx, cy, hx, hy).
    """
    inv = 1.0 / jnp.where(jnp.abs(direction) < EPS, EPS, direction)            # [R, 2]
    lo = (boxes[:, :2] - boxes[:, 2:] - origin)[None] * inv[:, None]          # [R, K, 2]
    hi = (boxes[:, :2] + boxes[:, 2:] - origin)[None] * inv[:, None]
    t_near = jnp.max(jnp.minimum(lo, hi), -1)
    t_far = jnp.min(jnp.maximum(lo, hi), -1)
    hit = (t_far >= jnp.maximum(t_near, 0.0))
    return jnp.where(hit, jnp.maximum(t_near, 0.0), jnp.inf)


def ray_disc(origin: jax.Array, direction: jax.Array, discs: jax.Array) -> jax.Array:
    """float32 [R, P] distance [m] along each ray to each disc `discs` [P, 3] (cx, cy, r)."""
    rel = discs[:, :2] - origin                                                # [P, 2]
    b = direction @ rel.T                                                      # [R, P]
    c = jnp.sum(rel ** 2, -1) - discs[:, 2] ** 2                               # [P]
    disc = b ** 2 - c
    t = b - jnp.sqrt(jnp.maximum(disc, 0.0))
    return jnp.where((disc >= 0) & (b + jnp.sqrt(jnp.maximum(disc, 0.0)) >= 0), jnp.maximum(t, 0.0), jnp.inf)


def scan(pose: jax.Array, boxes: jax.Array, discs: jax.Array, n_rays: int, range_min: float,
         range_max: float) -> jax.Array:
    """float32 [n_rays] lidar ranges [m] from `pose` (x, y, θ): ray k at θ + 2πk/n_rays; the
    nearest hit, clipped to [range_min, range_max] (range_max: nothing within range)."""
    ang = pose[2] + jnp.arange(n_rays) * (2 * jnp.pi / n_rays)
    d = jnp.stack([jnp.cos(ang), jnp.sin(ang)], -1)
    t = jnp.min(ray_box(pose[:2], d, boxes), -1)
    if discs.shape[0]:
        t = jnp.minimum(t, jnp.min(ray_disc(pose[:2], d, discs), -1))
    return jnp.clip(t, range_min, range_max)


def clearance(xy: jax.Array, boxes: jax.Array, discs: jax.Array) -> jax.Array:
    """float32 [] distance [m] from point `xy` [2] to the nearest box or disc (≤ 0 inside)."""
    q = jnp.abs(xy - boxes[:, :2]) - boxes[:, 2:]                              # [K, 2]
    outside = jnp.sqrt(jnp.sum(jnp.maximum(q, 0.0) ** 2, -1))
    d = jnp.min(outside + jnp.minimum(jnp.max(q, -1), 0.0))
    if discs.shape[0]:
        d = jnp.minimum(d, jnp.min(jnp.sqrt(jnp.sum((xy - discs[:, :2]) ** 2, -1)) - discs[:, 2]))
    return d


def occupancy(boxes: np.ndarray, discs: np.ndarray, resolution: float, width: float, height: float) -> np.ndarray:
    """bool [H, W] ground truth: cell (i, j) — the square `[j·res, (j+1)·res) × [i·res, (i+1)·res)`
    — is occupied when a box overlaps it (by more than 1 µm) or a disc covers its centre.
    `H = ceil(height/res)`, `W = ceil(width/res)`."""
    H, W = int(np.ceil(height / resolution)), int(np.ceil(width / resolution))
    ys, xs = (np.arange(H) + 0.5) * resolution, (np.arange(W) + 0.5) * resolution
    X, Y = np.meshgrid(xs, ys)
    occ = np.zeros((H, W), bool)
    half = resolution / 2 - 1e-6
    for cx, cy, hx, hy in np.asarray(boxes, np.float64):
        occ |= (np.abs(X - cx) < hx + half) & (np.abs(Y - cy) < hy + half)
    for cx, cy, r in np.asarray(discs).reshape(-1, 3):
        occ |= (X - cx) ** 2 + (Y - cy) ** 2 <= r * r
    return occ
