"""`make reproduce STUDY=navigation`: the navigation study's planner half, map once, then plan and drive.

Source: "Mobile robot navigation: A study on various DRL and traditional path planning algorithms",
2023 (docs/studies/navigation.md). The map-based stack in `house_nav`:

1. **Map the house once** (`map_house`): a scripted tour through every room (`TOUR`, poses every
   0.25 m along it, known pose), each scan into the log-odds grid (`hrljax.nav.mapping`); the
   costmap's lethal cells are the occupied cells grown by `inflation` m.
2. **Start–goal pairs** (`draw_pairs`): per world, `pairs` resets of `house_nav` (seeded) whose
   start and goal are free and connected on that world's ground-truth grid (its boxes rendered at
   the map's resolution, grown by the same `inflation`; walkers left out); the shortest path [m]
   on it is the reference for the path ratio.
3. **Run each planner with DWA** (`run_world`): navfn's Dijkstra and A* on the mapped costmap,
   once per episode, then DWA with the Waffle's settings (`hrljax.nav.dwa`), in (a) the mapped
   static house, (b) the furniture moved by up to `furniture_shift` m after mapping (the plan
   still uses the old map), (c) people walking (`layout.WALKER_ROUTES`).

Per episode: success (the goal reached within the time limit without a collision), collision,
path length ÷ shortest path and time to goal [s] (successful episodes), and compute per decision
[ms]: one DWA decision's time plus the planner's query time spread over the episode's decisions
(each timed unbatched, jitted, on this machine: `timing`). The planners and DWA are deterministic,
so intervals are over episodes (`hrljax.eval.stats.interval`). Writes `<out>/result.json` (with
provenance) and `<out>/result.md`.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import time

import jax
import jax.numpy as jnp
import numpy as np
import tyro

import hrljax
from hrljax.envs.house import geometry
from hrljax.envs.house import layout as L
from hrljax.envs.house.house import ROBOT_RADIUS, HouseParams
from hrljax.eval.episodes import episode_metrics
from hrljax.eval.stats import interval
from hrljax.nav import dwa as D
from hrljax.nav import mapping as M
from hrljax.nav import planners
from hrljax.pipelines.navigation_report import markdown
from hrljax.pipelines.stages import provenance

TOUR = ((1.0, 4.1), (1.9, 4.1), (1.9, 5.4), (0.6, 5.4), (2.9, 5.4), (2.9, 7.5), (2.9, 5.4), (1.9, 5.4),
        (1.9, 4.1), (4.75, 4.1), (4.75, 5.6), (3.9, 6.6), (5.6, 6.6), (4.75, 5.6), (4.75, 4.1), (8.2, 4.1),
        (8.2, 5.5), (9.6, 5.5), (7.5, 5.5), (7.5, 7.6), (7.5, 5.5), (8.2, 5.5), (8.2, 4.1), (7.4, 4.1),
        (7.4, 2.9), (8.5, 2.9), (8.5, 0.5), (6.2, 0.5), (6.2, 2.9), (5.6, 1.6), (4.4, 1.6), (4.4, 0.5),
        (2.0, 0.5), (2.0, 2.8), (0.5, 2.8), (2.0, 2.8), (4.4, 2.8), (2.4, 2.8), (2.4, 4.1))
"""The mapping tour's waypoints (x, y) [m]: the hallway, each bedroom and the bathroom, the kitchen
and the living room, through the doorways (`layout.DOORS`)."""
PLANNERS = {"Dijkstra (navfn) + DWA": "navfn", "A* + DWA": "astar"}
"""The table's rows: name -> `dwa.grid_planner` method."""


@dataclasses.dataclass(frozen=True)
class NavigationConfig:
    """Settings of the planner half of the navigation study."""

    out: str = "runs/studies/navigation"
    """Where `result.json` and `result.md` go (`make reproduce` passes the study's folder under `benchmarks/`)."""
    pairs: int = 100
    """Start–goal pairs per world (the same pairs for both planners)."""
    seed: int = 0
    """Seed of the pairs (world w draws from `fold_in(PRNGKey(seed), w)`)."""
    resolution: float = 0.05
    """Map cell size [m] (TurtleBot3's map resolution)."""
    inflation: float = 0.25
    """Lethal inflation of the costmap [m]: the robot's 0.21 m radius and a margin."""
    furniture_shift: float = 0.5
    """World (b): largest furniture displacement [m] per axis from the mapped places."""
    episode_length: int = 400
    """Time limit [steps of 0.25 s]."""
    max_len: int = 512
    """Longest path the planners read back [cells]."""
    timing_repeats: int = 20
    """Timed calls per measured compute figure."""
    vx_samples: int = 20
    """DWA's linear-speed samples (the Waffle's 20)."""
    vth_samples: int = 40
    """DWA's angular-speed samples (the Waffle's 40)."""

    def __post_init__(self):
        if self.pairs < 1:
            raise ValueError(f"pairs must be >= 1, got {self.pairs!r}")
        if not 0.05 <= self.resolution <= 0.5:
            raise ValueError(f"resolution must be in [0.05, 0.5] m, got {self.resolution!r}")
        if not ROBOT_RADIUS <= self.inflation < L.DOOR_WIDTH / 2:
            raise ValueError(f"inflation must be in [{ROBOT_RADIUS}, {L.DOOR_WIDTH / 2}) m (the robot's radius to "
                             f"half a doorway), got {self.inflation!r}")
        if self.episode_length < 1 or self.timing_repeats < 1:
            raise ValueError(f"episode_length and timing_repeats must be >= 1, got {self.episode_length!r}, "
                             f"{self.timing_repeats!r}")


def worlds(cfg: NavigationConfig) -> dict[str, HouseParams]:
    """The three worlds: name -> `house_nav` params (doors stay open in all)."""
    def world(shift, walkers):
        return HouseParams(furniture_shift=jnp.float32(shift), door_shut=jnp.float32(0.0), walkers=jnp.float32(walkers))
    return {"static": world(0.0, 0.0), "furniture moved": world(cfg.furniture_shift, 0.0), "people walking": world(0.0, 1.0)}


def tour_poses(spacing: float = 0.25) -> np.ndarray:
    """float32 [T, 3] poses (x, y [m], heading [rad] along the leg) every `spacing` m along `TOUR`."""
    out = []
    for a, b in zip(TOUR[:-1], TOUR[1:]):
        a, b = np.asarray(a), np.asarray(b)
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing)))
        heading = np.arctan2(*(b - a)[::-1])
        out += [(*(a + (b - a) * k / n), heading) for k in range(n)]
    return np.asarray(out + [(*TOUR[-1], 0.0)], np.float32)


def map_house(env, cfg: NavigationConfig) -> dict:
    """The map from the tour: `grid` (a `mapping.Grid`), `free` bool [H, W] (the costmap's free
    cells), the tour's `poses`, and its quality: IoU of the occupied cells with the ground truth on
    the seen cells, the seen fraction and the tour's least clearance [m]. Raises if the tour
    passes through an obstacle."""
    info = env.reset(jax.random.PRNGKey(0), worlds(cfg)["static"]).info
    poses = tour_poses()
    clear = np.asarray(jax.vmap(lambda p: geometry.clearance(p, info["boxes"], jnp.zeros((0, 3))))(jnp.asarray(poses[:, :2])))
    if clear.min() < ROBOT_RADIUS:
        raise ValueError(f"the mapping tour passes {clear.min():.3f} m from an obstacle at {poses[clear.argmin(), :2]}")
    scans = jax.vmap(lambda p: env.scan(p, info))(jnp.asarray(poses))
    spec = M.GridSpec(resolution=cfg.resolution)
    grid = M.map_trajectory(jnp.asarray(poses), scans, spec)
    truth = geometry.occupancy(np.concatenate([L.wall_boxes(), L.FURNITURE]), np.zeros((0, 3)), cfg.resolution,
                               L.WIDTH, L.HEIGHT)
    free = ~planners.inflate(M.occupied(grid), cfg.inflation / cfg.resolution)
    return {"grid": grid, "free": free, "poses": poses,
            "iou": float(M.iou(M.occupied(grid), jnp.asarray(truth), grid.seen)),
            "seen": float(grid.seen.mean()), "tour_clearance_m": float(clear.min())}


def _cell(xy: np.ndarray, res: float) -> np.ndarray:
    """int32 [..., 2] (row, col) of points `xy` [..., 2] [m]."""
    return np.floor(np.asarray(xy)[..., ::-1] / res).astype(np.int32)


def draw_pairs(env, params: HouseParams, key: jax.Array, cfg: NavigationConfig) -> dict:
    """The first `cfg.pairs` reset keys, of `4·pairs` drawn from `key`, whose start and goal are
    connected on the world's inflated ground-truth grid: `keys` [n, 2], `start`, `goal` [n, 2] [m]
    and `shortest_m` [n] (the shortest path on that grid [m]). Raises when fewer qualify."""
    keys = jax.random.split(key, 4 * cfg.pairs)
    info = jax.jit(jax.vmap(lambda k: env.reset(jax.random.split(k)[0], params).info))(keys)
    boxes, start, goal = (np.asarray(info[k]) for k in ("boxes", "start", "goal"))
    truth = np.stack([geometry.occupancy(b, np.zeros((0, 3)), cfg.resolution, L.WIDTH, L.HEIGHT) for b in boxes])
    free = ~jax.jit(jax.vmap(lambda o: planners.inflate(o, cfg.inflation / cfg.resolution)))(jnp.asarray(truth))
    s, g = _cell(start, cfg.resolution), _cell(goal, cfg.resolution)
    field = jax.jit(jax.vmap(planners.distance_field))(free, jnp.asarray(g))
    cost = np.asarray(field)[np.arange(len(s)), s[:, 0], s[:, 1]] * cfg.resolution
    ok = np.flatnonzero(np.isfinite(cost))[:cfg.pairs]
    if len(ok) < cfg.pairs:
        raise ValueError(f"only {len(ok)} of {len(keys)} draws are connected on the ground truth; pairs must be <= that")
    return {"keys": keys[ok], "start": start[ok], "goal": goal[ok], "shortest_m": cost[ok]}


def _median_ms(fn, *args, repeats: int) -> float:
    """Median wall-clock [ms] of `fn(*args)` (jitted, compiled first) over `repeats` calls."""
    jax.block_until_ready(fn(*args))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(1e3 * (time.perf_counter() - t0))
    return float(np.median(times))


def timing(env, mapped: dict, pairs: dict, dwa_cfg: D.DWAConfig, cfg: NavigationConfig) -> dict:
    """Compute [ms], unbatched and jitted on this machine: `dwa_decision_ms` (one DWA decision, the
    median over `timing_repeats` calls at the mapping tour's first pose) and, per planner, its
    query time: the median over `timing_repeats` calls of each of the first five pairs, averaged."""
    info = env.reset(jax.random.PRNGKey(0)).info
    pose = jnp.asarray(mapped["poses"][0])
    ranges = env.scan(pose, info)
    path = D.straight_line()(pose[:2], pose[:2] + 1.0)
    decide = jax.jit(lambda p, v, r, pa: D.choose(p, v, r, pa, dwa_cfg).command)
    out = {"dwa_decision_ms": _median_ms(decide, pose, jnp.array([0.1, 0.0]), ranges, path, repeats=cfg.timing_repeats)}
    for name, method in PLANNERS.items():
        plan = jax.jit(D.grid_planner(mapped["free"], (0.0, 0.0), cfg.resolution, cfg.max_len, method=method))
        per_pair = [_median_ms(plan, jnp.asarray(pairs["start"][i]), jnp.asarray(pairs["goal"][i]),
                               repeats=cfg.timing_repeats) for i in range(min(5, len(pairs["start"])))]
        out[f"{name} plan_ms"] = float(np.mean(per_pair))
    return out


def runners(env, mapped: dict, dwa_cfg: D.DWAConfig, cfg: NavigationConfig) -> dict:
    """Per planner, a jitted `fn(keys [n, 2], params) -> episode_metrics` of DWA on its plan (one
    compilation per planner, shared by the worlds)."""
    def runner(method):
        policy = D.dwa_policy(dwa_cfg, D.grid_planner(mapped["free"], (0.0, 0.0), cfg.resolution, cfg.max_len,
                                                      method=method))
        return jax.jit(lambda keys, params: episode_metrics(env, policy, keys[0], keys.shape[0], params=params, keys=keys))
    return {name: runner(method) for name, method in PLANNERS.items()}


def run_world(env, params: HouseParams, pairs: dict, run_fns: dict, times: dict) -> dict:
    """Each planner with DWA on the world's pairs: name -> per-episode lists (`success`,
    `collision`, `path_ratio`, `time_to_goal_s`, `compute_ms`; NaN where undefined) and their
    `intervals`."""
    out = {}
    for name, fn in run_fns.items():
        m = fn(jnp.asarray(pairs["keys"]), params)
        goal, hit, steps, travel = (np.asarray(m[k], float) for k in ("goal", "collision", "length", "travel"))
        ok = goal > 0
        rows = {"success": ok.astype(float), "collision": hit,
                "path_ratio": np.where(ok, travel / pairs["shortest_m"], np.nan),
                "time_to_goal_s": np.where(ok, steps * env.dt, np.nan),
                "compute_ms": times["dwa_decision_ms"] + times[f"{name} plan_ms"] / steps}
        out[name] = {k: [float(x) for x in v] for k, v in rows.items()}
        out[name]["intervals"] = {k: interval(v) for k, v in rows.items()}
    return out


def run(cfg: NavigationConfig, log=print) -> dict:
    """The whole planner half; returns the result (also written under `cfg.out`)."""
    t0 = time.perf_counter()
    prov = provenance("hrljax.pipelines.navigation")
    env = hrljax.make("house_nav", observe_full=True, episode_length=cfg.episode_length)
    dwa_cfg = D.DWAConfig(vx_samples=cfg.vx_samples, vth_samples=cfg.vth_samples)
    mapped = map_house(env, cfg)
    run_fns = runners(env, mapped, dwa_cfg, cfg)
    results, pair_info, times = {}, {}, None
    out = pathlib.Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    for w, (world, params) in enumerate(worlds(cfg).items()):
        pairs = draw_pairs(env, params, jax.random.fold_in(jax.random.PRNGKey(cfg.seed), w), cfg)
        times = times or timing(env, mapped, pairs, dwa_cfg, cfg)
        results[world] = run_world(env, params, pairs, run_fns, times)
        pair_info[world] = {"shortest_m": interval(pairs["shortest_m"]), "n": len(pairs["keys"])}
        log(f"{world}: " + ", ".join(f"{k} success {v['intervals']['success']['mean']:.2f}" for k, v in results[world].items())
            + f" ({time.perf_counter() - t0:.0f} s)")
        result = {"provenance": prov, "config": dataclasses.asdict(cfg), "dwa": dataclasses.asdict(dwa_cfg),
                  "map": {k: mapped[k] for k in ("iou", "seen", "tour_clearance_m")} | {"tour_poses": len(mapped["poses"])},
                  "pairs": pair_info, "timing": times, "results": results, "complete": w == len(worlds(cfg)) - 1,
                  "seconds": time.perf_counter() - t0}
        (out / "result.json").write_text(json.dumps(result, indent=1, allow_nan=True) + "\n")   # after every world
        (out / "result.md").write_text(markdown(result))
    return result


def main(argv=None) -> int:
    cfg = tyro.cli(NavigationConfig, args=argv)
    res = run(cfg)
    print(f"wrote {cfg.out}/result.json, result.md ({res['seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
