"""The DWA local planner (dynamic window approach), as ROS's `dwa_local_planner` scores it.

The navigation study ("Mobile robot navigation: A study on various DRL and traditional path
planning algorithms", 2023, §3.4.3) follows a global plan with DWA: sample `(v, ω)` within the
dynamic window, forward-simulate each pair for `sim_time`, drop the trajectories that collide,
and pick the least cost

    path_distance_bias · (distance to the path) + goal_distance_bias · (distance to the local goal)
    + occdist_scale · (largest obstacle cost along the trajectory, 0–254).

Choices, each written down in `DWAConfig`:

* The defaults are TurtleBot3 Waffle's published DWA settings (`dwa_local_planner_params_waffle.yaml`):
  speeds ±0.26 m/s and 1.82 rad/s, accelerations 2.5 m/s² and 3.2 rad/s², `sim_time` 2 s, 20 × 40
  samples, biases 32 and 20, `occdist_scale` 0.02. ROS measures both distances in cells and
  scales each bias by the cell size, so here they are in metres with the biases as given.
* The dynamic window is what the robot can reach in one control period `dt` (the env's 0.25 s)
  from its current velocity; a pair is kept only when its wheel speeds `v ∓ ω·b/2` are within
  `v_max` (what `house_nav` executes unchanged). The window's point nearest a stop is always a
  sample, so a robot that is clear always has a trajectory to take.
* Obstacles are the current scan's end points in the world frame (ROS's obstacle layer marks
  the same points in its local costmap): a trajectory collides where any simulated pose comes
  within `robot_radius + safety_margin` of one. The obstacle cost of a pose at distance d from
  the nearest point is the costmap's inflation, 252·exp(−`cost_scaling_factor`·(d − r)) for
  d ≤ `inflation_radius`, else 0.
* Distances are Euclidean at the trajectory's end (ROS uses a grid wavefront in the local
  costmap): to the nearest path point, and to the local goal, the furthest path point ahead of
  the robot within `local_goal_distance` (the TurtleBot3 local costmap's 3 m window, halved),
  both in a straight line and along the path. The bound along the path stands in for the
  wavefront's way round obstacles: with the straight-line bound alone, at the end of a long wall
  the local goal lies behind the wall and every way round it first increases the Euclidean
  goal distance, so DWA stalls there.
* ROS adds the same two distances measured at a point `forward_point_distance` (the Waffle's
  0.325 m) ahead of the end pose, with the same biases ("alignment" and "goal front"): without
  them turning in place never changes the cost, and a robot facing away from its path stays put.
  They are kept (0 turns them off) and, as in ROS, dropped near the goal: within twice that
  distance here (at ROS's once, a robot heading for the goal stops about 0.33 m short, where a
  step forward brings the end point as much closer as it takes the front point past the goal).
  ROS's oscillation guard is not modelled.

`dwa_policy` wraps it as a `WithMemory` policy of `house_nav` (`observe_full=True`) for
`hrljax.eval.episodes.episode_metrics`: once per episode, from its reset observation, it asks a
global planner for a path (default: the straight segment to the goal, the plan of an empty map)
and keeps it in the memory.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from hrljax.agents.common.acting import WithMemory
from hrljax.nav import planners

N_RAYS = 360
"""Rays of the scan the policy reads from `house_nav`'s full observation."""


@dataclasses.dataclass(frozen=True)
class DWAConfig:
    """DWA settings (defaults: TurtleBot3 Waffle's; see the module docstring)."""

    v_min: float = -0.26
    """Lowest linear speed [m/s] (negative: reversing allowed, as the Waffle's `min_vel_x`)."""
    v_max: float = 0.26
    """Highest linear speed [m/s], also each wheel's limit."""
    w_max: float = 1.82
    """Highest angular speed magnitude [rad/s]."""
    acc_v: float = 2.5
    """Linear acceleration limit [m/s²]."""
    acc_w: float = 3.2
    """Angular acceleration limit [rad/s²]."""
    wheel_separation: float = 0.287
    """Distance between the wheels [m]."""
    dt: float = 0.25
    """Control period [s]: the dynamic window is what one period can reach."""
    sim_time: float = 2.0
    """Forward-simulation horizon [s]."""
    sim_dt: float = 0.125
    """Forward-simulation step [s]."""
    vx_samples: int = 20
    """Linear-speed samples across the window."""
    vth_samples: int = 40
    """Angular-speed samples across the window."""
    path_distance_bias: float = 32.0
    """Weight of the end point's distance to the global path [1/m]."""
    goal_distance_bias: float = 20.0
    """Weight of the end point's distance to the local goal [1/m]."""
    occdist_scale: float = 0.02
    """Weight of the trajectory's largest obstacle cost (0–254)."""
    forward_point_distance: float = 0.325
    """Distance [m] ahead of the end pose of the point the alignment terms measure (0: off)."""
    robot_radius: float = 0.21
    """Radius of the robot's disc [m] (`house_nav`'s collision radius)."""
    safety_margin: float = 0.02
    """Added to `robot_radius` in the collision test [m] (the scan samples surfaces at 1°)."""
    inflation_radius: float = 0.5
    """Distance [m] from an obstacle beyond which its cost is 0."""
    cost_scaling_factor: float = 10.0
    """Decay [1/m] of the inflation cost (ROS's default)."""
    local_goal_distance: float = 1.5
    """Reach [m] of the local goal along the path."""
    range_min: float = 0.12
    """Lidar minimum range [m]: readings at it are ignored."""
    range_max: float = 3.5
    """Lidar maximum range [m]: readings at it are no obstacle."""

    def __post_init__(self):
        if not self.v_min <= 0 < self.v_max or self.w_max <= 0:
            raise ValueError(f"need v_min <= 0 < v_max and w_max > 0, got v_min={self.v_min!r}, "
                             f"v_max={self.v_max!r}, w_max={self.w_max!r}")
        for name in ("acc_v", "acc_w", "dt", "sim_dt", "robot_radius", "local_goal_distance"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if self.sim_time < self.sim_dt:
            raise ValueError(f"sim_time must be >= sim_dt ({self.sim_dt}), got {self.sim_time!r}")
        if self.vx_samples < 2 or self.vth_samples < 2:
            raise ValueError(f"vx_samples and vth_samples must be >= 2, got {self.vx_samples!r}, {self.vth_samples!r}")
        if self.forward_point_distance < 0:
            raise ValueError(f"forward_point_distance must be >= 0, got {self.forward_point_distance!r}")
        if self.inflation_radius < self.robot_radius:
            raise ValueError(f"inflation_radius must be >= robot_radius ({self.robot_radius}), "
                             f"got {self.inflation_radius!r}")


class Choice(NamedTuple):
    """One DWA decision."""

    command: jax.Array
    """float32 [2] the chosen (v [m/s], ω [rad/s]); (0, 0) when every sample collides."""
    trajectory: jax.Array
    """float32 [S, 3] its forward simulation (poses after each `sim_dt`)."""
    cost: jax.Array
    """float32 [] its cost (inf when every sample collides)."""
    n_valid: jax.Array
    """int32 [] samples that are feasible and collision-free."""


def window(vel: jax.Array, cfg: DWAConfig) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The samples of the dynamic window around `vel` [2] (v [m/s], ω [rad/s]): v and ω, float32
    [N] (N = vx_samples · vth_samples + 1, the last the window's point nearest a stop), and bool
    [N]: the pairs whose wheel speeds are within `v_max`."""
    v_lo, v_hi = jnp.maximum(cfg.v_min, vel[0] - cfg.acc_v * cfg.dt), jnp.minimum(cfg.v_max, vel[0] + cfg.acc_v * cfg.dt)
    w_lo, w_hi = jnp.maximum(-cfg.w_max, vel[1] - cfg.acc_w * cfg.dt), jnp.minimum(cfg.w_max, vel[1] + cfg.acc_w * cfg.dt)
    v, w = jnp.meshgrid(jnp.linspace(v_lo, v_hi, cfg.vx_samples), jnp.linspace(w_lo, w_hi, cfg.vth_samples))
    v = jnp.append(v.reshape(-1), jnp.clip(0.0, v_lo, v_hi))
    w = jnp.append(w.reshape(-1), jnp.clip(0.0, w_lo, w_hi))
    ok = jnp.abs(v) + jnp.abs(w) * cfg.wheel_separation / 2 <= cfg.v_max + 1e-6
    return v, w, ok


def simulate(pose: jax.Array, v: jax.Array, w: jax.Array, cfg: DWAConfig) -> jax.Array:
    """float32 [N, S, 3] poses after each of S = round(sim_time / sim_dt) steps at constant
    `(v, ω)` [N] from `pose` [3], each step along its chord (heading at mid-step, as `house_nav`)."""
    n_steps = max(1, round(cfg.sim_time / cfg.sim_dt))

    def step(p, _):
        mid = p[:, 2] + w * cfg.sim_dt / 2
        nxt = jnp.stack([p[:, 0] + v * cfg.sim_dt * jnp.cos(mid), p[:, 1] + v * cfg.sim_dt * jnp.sin(mid),
                         p[:, 2] + w * cfg.sim_dt], -1)
        return nxt, nxt

    _, traj = jax.lax.scan(step, jnp.broadcast_to(pose, (v.shape[0], 3)), None, length=n_steps)
    return jnp.moveaxis(traj, 0, 1)


def scan_points(pose: jax.Array, ranges: jax.Array, cfg: DWAConfig) -> jax.Array:
    """float32 [R, 2] the scan's end points [m] in the world; rays without a return (at
    `range_max`, or at `range_min`: too close) are placed far away (1e6 m)."""
    ang = pose[2] + jnp.arange(ranges.shape[0]) * (2 * jnp.pi / ranges.shape[0])
    pts = pose[:2] + ranges[:, None] * jnp.stack([jnp.cos(ang), jnp.sin(ang)], -1)
    valid = (ranges > cfg.range_min + 1e-6) & (ranges < cfg.range_max - 1e-6)
    return jnp.where(valid[:, None], pts, 1e6)


def obstacle_cost(d: jax.Array, cfg: DWAConfig) -> jax.Array:
    """float32 [...] the costmap cost (0–254) at distance `d` [m] from the nearest obstacle:
    254 within the robot's disc plus margin, the inflation decay out to `inflation_radius`, else 0."""
    r = cfg.robot_radius + cfg.safety_margin
    decay = 252.0 * jnp.exp(-cfg.cost_scaling_factor * (d - r))
    return jnp.where(d < r, 254.0, jnp.where(d <= cfg.inflation_radius, decay, 0.0))


def local_goal(xy: jax.Array, path: jax.Array, cfg: DWAConfig) -> jax.Array:
    """float32 [2] the furthest point of `path` [L, 2] at or after its point nearest `xy` [2]
    that lies within `local_goal_distance` of `xy` and no further than that along the path
    from the nearest point (the nearest point itself if none does)."""
    d = jnp.linalg.norm(path - xy, axis=-1)
    i0 = jnp.argmin(d)
    along = jnp.concatenate([jnp.zeros(1), jnp.cumsum(jnp.linalg.norm(jnp.diff(path, axis=0), axis=-1))])
    idx = jnp.arange(path.shape[0])
    ahead = (idx >= i0) & (d <= cfg.local_goal_distance) & (along - along[i0] <= cfg.local_goal_distance)
    return path[jnp.max(jnp.where(ahead, idx, i0))]


def choose(pose: jax.Array, vel: jax.Array, ranges: jax.Array, path: jax.Array, cfg: DWAConfig) -> Choice:
    """The DWA decision at `pose` [3] (x, y [m], θ [rad]) moving at `vel` [2] (v, ω), with the
    scan `ranges` [R] [m] and the global `path` [L, 2] [m] (its last point the goal)."""
    v, w, ok = window(vel, cfg)
    traj = simulate(pose, v, w, cfg)                                             # [N, S, 3]
    pts = scan_points(pose, ranges, cfg)                                         # [R, 2]
    d = jnp.sqrt(jnp.min(jnp.sum((traj[:, :, None, :2] - pts[None, None]) ** 2, -1), -1))   # [N, S]
    occ = jnp.max(obstacle_cost(d, cfg), -1)                                     # [N]
    valid = ok & (occ < 254.0)
    end = traj[:, -1, :2]
    front = end + cfg.forward_point_distance * jnp.stack([jnp.cos(traj[:, -1, 2]), jnp.sin(traj[:, -1, 2])], -1)
    target = local_goal(pose[:2], path, cfg)
    cost = cfg.occdist_scale * occ
    near = jnp.linalg.norm(path[-1] - pose[:2]) <= 2 * cfg.forward_point_distance
    for point, weight in ((end, 1.0), (front, jnp.where(near, 0.0, 1.0))):
        path_d = jnp.min(jnp.linalg.norm(point[:, None] - path[None], axis=-1), -1)
        goal_d = jnp.linalg.norm(point - target, axis=-1)
        cost = cost + weight * (cfg.path_distance_bias * path_d + cfg.goal_distance_bias * goal_d)
    cost = jnp.where(valid, cost, jnp.inf)
    k = jnp.argmin(cost)
    any_valid = jnp.isfinite(cost[k])
    command = jnp.where(any_valid, jnp.stack([v[k], w[k]]), 0.0)
    return Choice(command=command.astype(jnp.float32), trajectory=traj[k], cost=cost[k],
                  n_valid=jnp.sum(valid).astype(jnp.int32))


def straight_line(n_points: int = 64) -> Callable[[jax.Array, jax.Array], jax.Array]:
    """A global planner for an empty map: `plan(start [2], goal [2]) -> [n_points, 2]` points
    evenly along the segment, the goal last."""
    def plan(start, goal):
        s = jnp.linspace(0.0, 1.0, n_points)[:, None]
        return (1 - s) * start + s * goal
    return plan


def grid_planner(free: jax.Array, origin: tuple[float, float], resolution: float, max_len: int = 400,
                 connectivity: int = 8, n_points: int = 64, method: str = "navfn") -> Callable[[jax.Array, jax.Array], jax.Array]:
    """A global planner on a map: `plan(start [2], goal [2]) -> [n_points, 2]` [m] on `free` bool
    [H, W] (the inflated costmap's free cells; cell (i, j) spans `[x0 + j·res, x0 + (j+1)·res) ×
    [y0 + i·res, y0 + (i+1)·res)`). `method`: `"navfn"`, navfn's Dijkstra (`planners.distance_field`
    from the goal's cell, then steepest descent from the start's), or `"astar"`
    (`planners.astar`, its path read back from the parents). The path's cells (at most `max_len`)
    are resampled to `n_points` (every `max_len / n_points`-th cell), their centres in metres with
    the goal itself last. Without a path the plan stays at the start (DWA then holds still)."""
    if method not in ("navfn", "astar"):
        raise ValueError(f"method must be 'navfn' or 'astar', got {method!r}")
    H, W = free.shape
    x0 = jnp.asarray(origin, jnp.float32)
    stride = max(1, max_len // n_points)

    def cell(xy):
        ij = jnp.floor((xy - x0) / resolution).astype(jnp.int32)
        return jnp.stack([jnp.clip(ij[1], 0, H - 1), jnp.clip(ij[0], 0, W - 1)])

    def cells_of(start, goal):
        if method == "navfn":
            field = planners.distance_field(free, cell(goal), connectivity)
            cells = planners.descend(field, cell(start), max_len, connectivity)
            return cells, jnp.isfinite(field[cell(start)[0], cell(start)[1]])
        found = planners.astar(free, cell(start), cell(goal), connectivity)
        return (planners.extract_path(found.parent, cell(start), cell(goal), W, max_len),
                jnp.isfinite(found.cost))

    def plan(start, goal):
        cells, reached = cells_of(start, goal)
        cells = cells[::stride][:n_points]
        pts = x0 + (cells[:, ::-1].astype(jnp.float32) + 0.5) * resolution
        pts = jnp.concatenate([pts, jnp.broadcast_to(pts[-1], (n_points - pts.shape[0], 2))])
        return jnp.where(reached, pts.at[-1].set(goal), start[None] * jnp.ones((n_points, 1)))

    return plan


def split_observation(obs: jax.Array, v_max: float = 0.26, w_max: float = 1.82) -> tuple[jax.Array, ...]:
    """`house_nav`'s full observation (`observe_full=True`) [n_beams + 10 + 360] -> pose [3],
    goal [2], ranges [360] [m], velocity [2] (v [m/s], ω [rad/s]); read from its end, so any
    `n_beams` works."""
    ext = obs[-(N_RAYS + 5):]
    vel = obs[-(N_RAYS + 7):-(N_RAYS + 5)] * jnp.array([v_max, w_max])
    return ext[:3], ext[3:5], ext[5:] * 3.5, vel


def dwa_policy(cfg: DWAConfig = DWAConfig(), planner: Callable | None = None, path_points: int = 64) -> WithMemory:
    """DWA as a `WithMemory` policy of `house_nav` with `observe_full=True`: `step(obs, key,
    memory) -> (action [2], memory)`. The memory holds the episode's global path [path_points, 2]
    [m], planned once per episode by its `begin`, from the reset observation, with
    `planner(start [2], goal [2]) -> [path_points, 2]` (default `straight_line`): the episode
    evaluator calls `begin` on the batch of reset observations before its scan, so the planner
    runs once per episode, never inside a step."""
    plan = planner or straight_line(path_points)

    def begin(obs):
        pose, goal, _, _ = split_observation(obs, cfg.v_max, cfg.w_max)
        return {"path": plan(pose[:2], goal).astype(jnp.float32)}

    def step(obs, key, memory):
        del key
        pose, _, ranges, vel = split_observation(obs, cfg.v_max, cfg.w_max)
        return choose(pose, vel, ranges, memory["path"], cfg).command, memory

    init = {"path": jnp.zeros((path_points, 2), jnp.float32)}
    return WithMemory(init=init, step=step, begin=begin)
