"""Occupancy mapping from lidar scans: a log-odds grid, cells marked and cleared by ray tracing.

The navigation study ("Mobile robot navigation: A study on various DRL and traditional path
planning algorithms", 2023, §3.3) maps the house with gmapping: an occupancy grid of 5–50 cm
cells, occupancy probability 0–100 % and −1 for unknown, cells marked and cleared by ray
tracing, the robot localised by AMCL. Here the pose is known (given per scan) by default, with
odometry drift as an option (`drifted_poses`); the map is the standard log-odds grid
(Thrun, Burgard & Fox, *Probabilistic Robotics*, ch. 9):

* For each ray of a scan the cells its beam crossed gain `l_free` (< 0) and, when the beam
  returned (range below `range_max`), the cell of its end point gains `l_occ` (> 0). Within
  one scan a cell is updated once: marked if any beam ended in it, else cleared if any beam
  crossed it (so two rays through one cell do not count twice, and an end point is never
  cleared by a neighbouring ray). Log-odds are clipped to `[l_min, l_max]` so a changed world
  can be re-learned.
* Ray tracing is **fixed-size ray marching**: every ray is sampled at `samples_per_cell`
  points per cell width out to `range_max`, the samples before the range clear their cells. A
  fixed sample count keeps shapes static under `jit` and `vmap` (a Bresenham walk has a
  data-dependent length); two samples per cell visit every cell a ray crosses except corners
  it clips by less than half a cell.
* A reading at `range_min` or below is the sensor's "too close" value (the env clips to it)
  and updates nothing.

Cell `(i, j)` is the square `[x0 + j·res, x0 + (j+1)·res) × [y0 + i·res, y0 + (i+1)·res)`
(row = y, as in `hrljax.envs.house.geometry.occupancy`, the ground truth it is tested against).
Rays follow the env's convention: ray k of an R-ray scan points at `θ + 2πk/R`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp


@dataclasses.dataclass(frozen=True)
class GridSpec:
    """The grid's geometry and the sensor model (hashable: a static argument under `jit`)."""

    width: float = 10.0
    """Extent along x [m]."""
    height: float = 8.0
    """Extent along y [m]."""
    resolution: float = 0.05
    """Cell size [m], in [0.05, 0.5] (the study's 5–50 cm)."""
    origin: tuple[float, float] = (0.0, 0.0)
    """World coordinates (x0, y0) [m] of the grid's lower-left corner."""
    range_min: float = 0.12
    """Lidar minimum range [m]; readings at or below it are ignored."""
    range_max: float = 3.5
    """Lidar maximum range [m]; a reading at it is a beam that returned nothing."""
    l_occ: float = 0.85
    """Log-odds added to a cell a beam ended in (p = 0.7)."""
    l_free: float = -0.4
    """Log-odds added to a cell a beam crossed (p = 0.4)."""
    l_min: float = -4.0
    """Lower clip of the log-odds."""
    l_max: float = 4.0
    """Upper clip of the log-odds."""
    samples_per_cell: int = 2
    """Ray-marching samples per cell width."""

    def __post_init__(self):
        if not 0.05 - 1e-9 <= self.resolution <= 0.5 + 1e-9:
            raise ValueError(f"resolution must be in [0.05, 0.5] m, got {self.resolution!r}")
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"width and height must be > 0 m, got {self.width!r}, {self.height!r}")
        if not 0 <= self.range_min < self.range_max:
            raise ValueError(f"need 0 <= range_min < range_max, got {self.range_min!r}, {self.range_max!r}")
        if not (self.l_occ > 0 > self.l_free and self.l_min < 0 < self.l_max):
            raise ValueError(f"need l_occ > 0 > l_free and l_min < 0 < l_max, got l_occ={self.l_occ!r}, "
                             f"l_free={self.l_free!r}, l_min={self.l_min!r}, l_max={self.l_max!r}")
        if self.samples_per_cell < 1:
            raise ValueError(f"samples_per_cell must be >= 1, got {self.samples_per_cell!r}")

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) cells: `ceil(height / resolution)`, `ceil(width / resolution)`."""
        return (math.ceil(self.height / self.resolution - 1e-9), math.ceil(self.width / self.resolution - 1e-9))

    @property
    def n_samples(self) -> int:
        """Ray-marching samples per ray (out to `range_max`)."""
        return math.ceil(self.range_max / self.resolution * self.samples_per_cell)


class Grid(NamedTuple):
    """An occupancy grid being built."""

    logodds: jax.Array
    """float32 [H, W] log-odds of occupancy (0: p = 0.5)."""
    seen: jax.Array
    """bool [H, W] cells any beam has updated (the rest are unknown)."""


def empty(spec: GridSpec) -> Grid:
    """The grid before any scan: log-odds 0, nothing seen."""
    return Grid(logodds=jnp.zeros(spec.shape, jnp.float32), seen=jnp.zeros(spec.shape, bool))


def _flat_cells(xy: jax.Array, spec: GridSpec) -> jax.Array:
    """int32 [...] flat index `i·W + j` of the cell holding each point `xy` [..., 2] [m]; `H·W`
    for points outside the grid (a scatter drops them)."""
    H, W = spec.shape
    ij = jnp.floor((xy - jnp.asarray(spec.origin)) / spec.resolution).astype(jnp.int32)
    inside = (ij[..., 0] >= 0) & (ij[..., 0] < W) & (ij[..., 1] >= 0) & (ij[..., 1] < H)
    return jnp.where(inside, ij[..., 1] * W + ij[..., 0], H * W)


def scan_masks(pose: jax.Array, ranges: jax.Array, spec: GridSpec) -> tuple[jax.Array, jax.Array]:
    """bool [H, W] twice: the cells one scan marks (a beam ended there) and clears (a beam
    crossed them, none ended there). `pose` [3] (x [m], y [m], θ [rad]); `ranges` [R] [m]."""
    H, W = spec.shape
    n_rays = ranges.shape[0]
    ang = pose[2] + jnp.arange(n_rays) * (2 * jnp.pi / n_rays)
    d = jnp.stack([jnp.cos(ang), jnp.sin(ang)], -1)                            # [R, 2]
    valid = ranges > spec.range_min + 1e-6
    hit = valid & (ranges < spec.range_max - 1e-6)
    eps = 0.01 * spec.resolution                  # end points just inside the surface they hit
    step = spec.resolution / spec.samples_per_cell
    t = (jnp.arange(spec.n_samples) + 0.5) * step                              # [S]
    pts = pose[:2] + t[None, :, None] * d[:, None, :]                          # [R, S, 2]
    crossed = valid[:, None] & (t[None, :] < jnp.minimum(ranges, spec.range_max)[:, None] - eps)
    free_idx = jnp.where(crossed, _flat_cells(pts, spec), H * W)
    end_idx = jnp.where(hit, _flat_cells(pose[:2] + (ranges + eps)[:, None] * d, spec), H * W)
    marked = jnp.zeros(H * W, bool).at[end_idx].set(True, mode="drop")
    cleared = jnp.zeros(H * W, bool).at[free_idx.reshape(-1)].set(True, mode="drop") & ~marked
    return marked.reshape(H, W), cleared.reshape(H, W)


def update(grid: Grid, pose: jax.Array, ranges: jax.Array, spec: GridSpec) -> Grid:
    """`grid` after one scan `ranges` [R] [m] taken at `pose` [3] (module docstring)."""
    marked, cleared = scan_masks(pose, ranges, spec)
    delta = jnp.where(marked, spec.l_occ, jnp.where(cleared, spec.l_free, 0.0))
    return Grid(logodds=jnp.clip(grid.logodds + delta, spec.l_min, spec.l_max), seen=grid.seen | marked | cleared)


@functools.partial(jax.jit, static_argnames="spec")
def map_trajectory(poses: jax.Array, scans: jax.Array, spec: GridSpec) -> Grid:
    """The grid built from scans `scans` [T, R] [m] taken at `poses` [T, 3] along a
    trajectory, in order (a `lax.scan`). Jitted; `jax.vmap` it over a leading batch of
    trajectories (`batched_maps`)."""
    def body(grid, x):
        return update(grid, x[0], x[1], spec), None

    grid, _ = jax.lax.scan(body, empty(spec), (poses, scans))
    return grid


@functools.partial(jax.jit, static_argnames="spec")
def batched_maps(poses: jax.Array, scans: jax.Array, spec: GridSpec) -> Grid:
    """One grid per trajectory: `poses` [B, T, 3], `scans` [B, T, R] -> `Grid` of [B, H, W]."""
    return jax.vmap(lambda p, s: map_trajectory(p, s, spec))(poses, scans)


def probability(grid: Grid) -> jax.Array:
    """float32 [H, W] occupancy probability `1 − 1 / (1 + exp(l))` (0.5 where unknown)."""
    return jax.nn.sigmoid(grid.logodds)


def occupied(grid: Grid, threshold: float = 0.65) -> jax.Array:
    """bool [H, W] cells seen with occupancy probability above `threshold` (gmapping's 0.65)."""
    return grid.seen & (probability(grid) > threshold)


def free_cells(grid: Grid, threshold: float = 0.196) -> jax.Array:
    """bool [H, W] cells seen with occupancy probability below `threshold` (map_server's 0.196)."""
    return grid.seen & (probability(grid) < threshold)


def to_ros(grid: Grid) -> jax.Array:
    """int8 [H, W] the study's map format: occupancy probability in percent 0–100, −1 unknown."""
    pct = jnp.round(100 * probability(grid)).astype(jnp.int8)
    return jnp.where(grid.seen, pct, jnp.int8(-1))


def drifted_poses(key: jax.Array, poses: jax.Array, sigma_xy: float, sigma_theta: float) -> jax.Array:
    """float32 [T, 3] the poses odometry would report along `poses` [T, 3]: each step's motion,
    in the robot frame, gets Gaussian noise (std `sigma_xy` [m] per axis, `sigma_theta` [rad])
    and the noisy motions are integrated from the true first pose, so the error drifts."""
    if sigma_xy < 0 or sigma_theta < 0:
        raise ValueError(f"sigma_xy and sigma_theta must be >= 0, got {sigma_xy!r}, {sigma_theta!r}")
    c, s = jnp.cos(poses[:-1, 2]), jnp.sin(poses[:-1, 2])
    dxy = poses[1:, :2] - poses[:-1, :2]
    local = jnp.stack([c * dxy[:, 0] + s * dxy[:, 1], -s * dxy[:, 0] + c * dxy[:, 1]], -1)  # [T-1, 2]
    dth = jnp.arctan2(jnp.sin(poses[1:, 2] - poses[:-1, 2]), jnp.cos(poses[1:, 2] - poses[:-1, 2]))
    k1, k2 = jax.random.split(key)
    local = local + sigma_xy * jax.random.normal(k1, local.shape)
    dth = dth + sigma_theta * jax.random.normal(k2, dth.shape)

    def step(pose, x):
        m, dt = x
        cc, ss = jnp.cos(pose[2]), jnp.sin(pose[2])
        nxt = jnp.stack([pose[0] + cc * m[0] - ss * m[1], pose[1] + ss * m[0] + cc * m[1], pose[2] + dt])
        return nxt, nxt

    _, rest = jax.lax.scan(step, poses[0].astype(jnp.float32), (local, dth))
    return jnp.concatenate([poses[:1].astype(jnp.float32), rest])


def iou(pred: jax.Array, truth: jax.Array, where: jax.Array) -> jax.Array:
    """float32 [] intersection over union of the occupied cells `pred`, `truth` (bool [H, W])
    restricted to the cells `where` (e.g. the observed ones); 1 when neither holds any."""
    p, t = pred & where, truth & where
    union = jnp.sum(p | t)
    return jnp.where(union > 0, jnp.sum(p & t) / jnp.maximum(union, 1), 1.0)
