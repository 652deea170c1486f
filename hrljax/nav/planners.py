"""Global planners on an occupancy grid: Dijkstra and A* (pure JAX, jittable, vmappable).

The navigation study ("Mobile robot navigation: A study on various DRL and traditional path
planning algorithms", 2023, §3.4) plans with ROS navfn (Dijkstra on the costmap) and names A*
(global_planner) as supported. Both are here, on a grid of free cells, 4- or 8-connected (a move
costs 1 cell, a diagonal √2; a diagonal never cuts a blocked corner: both cells beside it must be
free). Cells are `(row, col)` int32 [2]; `free` is bool [H, W].

Two formulations, each where it fits (no graph library runs under `jit`/`vmap`, so these are
written here):

* `best_first` — Dijkstra (`heuristic=False`) and A* (octile / Manhattan heuristic, which
  is consistent, so a closed cell is never reopened) with a **fixed-size open set**: arrays over
  all H·W cells hold g, the open and closed flags and the parent; each iteration of a
  `lax.while_loop` pops the open cell of least f = g + h (an `argmin` over the grid), closes
  it and relaxes its neighbours. Exactly the textbook algorithms, so the number of expanded cells
  is meaningful (A* expands no more than Dijkstra), and the parent array gives the path. Cost per
  iteration is O(H·W), so this suits a single query on a robot-sized map.
* `distance_field` — navfn's view: the cost-to-goal of **every** cell at once, by Gauss–
  Seidel fast sweeping (rows top-down and bottom-up, columns left-right and right-left, each a
  `lax.scan` relaxing a whole row from the previous one, repeated until nothing changes). Its
  fixed point satisfies Bellman's equation on every edge, so it equals Dijkstra's distances; a
  path follows the steepest descent (`descend`). A few rounds of O(H·W) work replace
  thousands of pops, so it is the fast one for many queries (`benchmarks/planners/`).

"No path" is the cost `NO_PATH` (`inf`), never an exception: an unreachable goal, a goal
or start on an obstacle.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

NO_PATH = float("inf")
"""Cost returned when the goal cannot be reached from the start."""
SQRT2 = math.sqrt(2.0)

_MOVES4 = ((-1, 0), (1, 0), (0, -1), (0, 1))
_MOVES8 = _MOVES4 + ((-1, -1), (-1, 1), (1, -1), (1, 1))


def _moves(connectivity: int) -> tuple[tuple[int, int], ...]:
    if connectivity not in (4, 8):
        raise ValueError(f"connectivity must be 4 or 8, got {connectivity!r}")
    return _MOVES4 if connectivity == 4 else _MOVES8


class Plan(NamedTuple):
    """Result of one `best_first` query."""

    cost: jax.Array
    """float32 [] — path cost [cells]; `NO_PATH` (inf) when the goal is unreachable."""
    expanded: jax.Array
    """int32 [] — cells popped from the open set (the goal's pop included)."""
    parent: jax.Array
    """int32 [H·W] — flat index of each cell's predecessor on its best path (−1: none)."""


def heuristic(cells: jax.Array, goal: jax.Array, connectivity: int) -> jax.Array:
    """float32 [...] admissible, consistent cost-to-go [cells] from `cells` [..., 2] to
    `goal` [2]: octile distance (8-connected) or Manhattan distance (4-connected)."""
    d = jnp.abs(cells - goal).astype(jnp.float32)
    if connectivity == 4:
        return d[..., 0] + d[..., 1]
    lo, hi = jnp.minimum(d[..., 0], d[..., 1]), jnp.maximum(d[..., 0], d[..., 1])
    return hi + (SQRT2 - 1.0) * lo


class _Search(NamedTuple):
    g: jax.Array
    open: jax.Array
    closed: jax.Array
    parent: jax.Array
    expanded: jax.Array
    done: jax.Array


def best_first(free: jax.Array, start: jax.Array, goal: jax.Array, connectivity: int = 8,
               use_heuristic: bool = True) -> Plan:
    """A* (`use_heuristic`) or Dijkstra from `start` to `goal` on `free` bool [H, W].

    See the module docstring (fixed-size open set). `start`, `goal`: int32 [2] (row, col).
    vmappable over maps and queries; under `vmap` the loop runs until every query has ended.
    """
    H, W = free.shape
    n = H * W
    moves = jnp.array(_moves(connectivity), jnp.int32)
    steps = jnp.where(jnp.all(moves != 0, axis=1), SQRT2, 1.0).astype(jnp.float32)
    rc = jnp.stack(jnp.meshgrid(jnp.arange(H), jnp.arange(W), indexing="ij"), -1).reshape(n, 2)
    h = heuristic(rc, goal, connectivity) if use_heuristic else jnp.zeros(n)
    flat_free = free.reshape(n)
    s, t = start[0] * W + start[1], goal[0] * W + goal[1]
    ok = flat_free[s] & flat_free[t]
    init = _Search(g=jnp.full(n, jnp.inf).at[s].set(0.0), open=jnp.zeros(n, bool).at[s].set(ok),
                   closed=jnp.zeros(n, bool), parent=jnp.full(n, -1, jnp.int32),
                   expanded=jnp.zeros((), jnp.int32), done=~ok)

    def inside(cell):
        return (cell[..., 0] >= 0) & (cell[..., 0] < H) & (cell[..., 1] >= 0) & (cell[..., 1] < W)

    def at(cell):
        c = jnp.clip(cell, 0, jnp.array([H - 1, W - 1]))
        return flat_free[c[..., 0] * W + c[..., 1]] & inside(cell)

    def body(st: _Search) -> _Search:
        f = jnp.where(st.open, st.g + h, jnp.inf)
        i = jnp.argmin(f)
        empty = ~jnp.isfinite(f[i])
        cell = rc[i]
        nb = cell + moves                                          # [M, 2]
        # a diagonal needs both cells beside it free (no corner cutting); for a straight move
        # both "side" cells are the target or the current cell
        side = at(cell + moves * jnp.array([1, 0])) & at(cell + moves * jnp.array([0, 1]))
        nb_i = jnp.clip(nb[:, 0], 0, H - 1) * W + jnp.clip(nb[:, 1], 0, W - 1)
        new_g = st.g[i] + steps
        better = at(nb) & side & ~st.closed[nb_i] & (new_g < st.g[nb_i]) & ~empty & (i != t)
        target = jnp.where(better, nb_i, n)                         # n: dropped (clipped duplicates)
        g = st.g.at[target].set(new_g, mode="drop")
        parent = st.parent.at[target].set(i, mode="drop")
        opened = st.open.at[target].set(True, mode="drop").at[i].set(False)
        return _Search(g=g, open=jnp.where(empty, st.open, opened), closed=st.closed.at[i].max(~empty),
                       parent=parent, expanded=st.expanded + (~empty).astype(jnp.int32), done=empty | (i == t))

    final = jax.lax.while_loop(lambda st: ~st.done, body, init)
    cost = jnp.where(final.closed[t], final.g[t], jnp.inf)
    return Plan(cost=cost.astype(jnp.float32), expanded=final.expanded, parent=final.parent)


def dijkstra(free: jax.Array, start: jax.Array, goal: jax.Array, connectivity: int = 8) -> Plan:
    """Dijkstra's algorithm (`best_first` without a heuristic)."""
    return best_first(free, start, goal, connectivity, use_heuristic=False)


def astar(free: jax.Array, start: jax.Array, goal: jax.Array, connectivity: int = 8) -> Plan:
    """A* with the octile (8-connected) or Manhattan (4-connected) heuristic."""
    return best_first(free, start, goal, connectivity, use_heuristic=True)


def extract_path(parent: jax.Array, start: jax.Array, goal: jax.Array, width: int, max_len: int) -> jax.Array:
    """int32 [max_len, 2] cells of the path from `start` to `goal` read back from `parent`
    [H·W] (a `Plan`'s); the rows after the path end repeat `goal` (so a follower stays
    there). Without a path it holds `start` only (then `goal` repeated is never reached)."""
    s = start[0] * width + start[1]

    def back(i, _):
        j = jnp.where((i == s) | (i < 0), i, parent[jnp.maximum(i, 0)])
        return j, i

    _, rev = jax.lax.scan(back, goal[0] * width + goal[1], None, length=max_len)
    length = jnp.argmax(rev == s) + 1                              # cells from goal to start
    reached = jnp.any(rev == s)
    idx = jnp.where(reached, jnp.clip(length - 1 - jnp.arange(max_len), 0, max_len - 1), 0)
    path = jnp.where(reached, rev[idx], s)
    path = jnp.where(jnp.arange(max_len) < jnp.where(reached, length, 1), path, jnp.where(reached, rev[0], s))
    return jnp.stack([path // width, path % width], -1).astype(jnp.int32)


# -- navfn: the whole distance field ---------------------------------------------------------


def _sweep_rows(d: jax.Array, free: jax.Array, diagonal: bool) -> jax.Array:
    """One top-down pass: each row relaxed from the (already updated) row above it."""
    big = jnp.inf

    def row(prev, xs):
        cur_d, cur_free, prev_free = xs
        best = jnp.minimum(cur_d, jnp.where(cur_free & prev_free, prev + 1.0, big))
        if diagonal:
            pad = jnp.full((1,), big)
            fpad = jnp.zeros((1,), bool)
            from_left = jnp.concatenate([pad, prev[:-1]])            # prev[c-1]
            from_right = jnp.concatenate([prev[1:], pad])            # prev[c+1]
            ok_left = prev_free & jnp.concatenate([fpad, cur_free[:-1]]) & cur_free
            ok_right = prev_free & jnp.concatenate([cur_free[1:], fpad]) & cur_free
            best = jnp.minimum(best, jnp.where(ok_left, from_left + SQRT2, big))
            best = jnp.minimum(best, jnp.where(ok_right, from_right + SQRT2, big))
        return best, best

    _, rest = jax.lax.scan(row, d[0], (d[1:], free[1:], free[:-1]))
    return jnp.concatenate([d[:1], rest])


def distance_field(free: jax.Array, goal: jax.Array, connectivity: int = 8, max_rounds: int = 64) -> jax.Array:
    """float32 [H, W] shortest-path cost [cells] from every cell to `goal` [2] (inf where
    blocked or unreachable), by fast sweeping (module docstring); stops when a round of four
    sweeps changes nothing or after `max_rounds` rounds."""
    diagonal = _moves(connectivity) is _MOVES8
    d0 = jnp.full(free.shape, jnp.inf).at[goal[0], goal[1]].set(0.0)
    d0 = jnp.where(free[goal[0], goal[1]], d0, jnp.inf)

    def one_round(d):
        d = _sweep_rows(d, free, diagonal)
        d = _sweep_rows(d[::-1], free[::-1], diagonal)[::-1]
        d = _sweep_rows(d.T, free.T, diagonal).T
        return _sweep_rows(d.T[::-1], free.T[::-1], diagonal)[::-1].T

    def body(c):
        d, _, k = c
        new = one_round(d)
        return new, jnp.any(new != d), k + 1

    d, _, _ = jax.lax.while_loop(lambda c: c[1] & (c[2] < max_rounds), body, (d0, jnp.array(True), 0))
    return d.astype(jnp.float32)


def descend(field: jax.Array, start: jax.Array, max_len: int, connectivity: int = 8) -> jax.Array:
    """int32 [max_len, 2] a path down `field` (a `distance_field`) from `start`: each
    step to the neighbour minimising move cost + field (so it is a shortest path); once at the
    goal (field 0), or from a cell with no path (field inf), the path stays put."""
    H, W = field.shape
    moves = jnp.array(_moves(connectivity), jnp.int32)
    steps = jnp.where(jnp.all(moves != 0, axis=1), SQRT2, 1.0)

    def step(cell, _):
        nb = cell + moves
        inside = (nb[:, 0] >= 0) & (nb[:, 0] < H) & (nb[:, 1] >= 0) & (nb[:, 1] < W)
        c = jnp.clip(nb, 0, jnp.array([H - 1, W - 1]))
        # a free cell beside a reachable one is reachable, so a finite field marks the free side
        # cells a diagonal needs (no corner cutting)
        side = jnp.isfinite(field[c[:, 0], cell[1]]) & jnp.isfinite(field[cell[0], c[:, 1]])
        total = jnp.where(inside & side, field[c[:, 0], c[:, 1]] + steps, jnp.inf)
        k = jnp.argmin(total)
        here = field[cell[0], cell[1]]
        nxt = jnp.where(jnp.isfinite(here) & (field[c[k, 0], c[k, 1]] < here), c[k], cell)
        return nxt, cell

    _, path = jax.lax.scan(step, start.astype(jnp.int32), None, length=max_len)
    return path


def inflate(occupied: np.ndarray | jax.Array, radius_cells: float) -> jax.Array:
    """bool [H, W] the costmap's lethal cells: `occupied` bool [H, W] grown by a disk of
    `radius_cells` (the robot's radius over the cell size), so planning for a point on it keeps
    the robot's footprint off obstacles (navfn's inflation layer, lethal part)."""
    r = int(math.ceil(radius_cells))
    occ = jnp.asarray(occupied, bool)
    out = occ
    for dr in range(-r, r + 1):
        for dc in range(-r, r + 1):
            if dr * dr + dc * dc <= radius_cells * radius_cells and (dr or dc):
                shifted = jnp.roll(occ, (dr, dc), axis=(0, 1))
                # roll wraps: clear the wrapped band
                rows = jnp.arange(occ.shape[0])[:, None] - dr
                cols = jnp.arange(occ.shape[1])[None, :] - dc
                valid = (rows >= 0) & (rows < occ.shape[0]) & (cols >= 0) & (cols < occ.shape[1])
                out = out | (shifted & valid)
    return out
