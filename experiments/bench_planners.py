"""Planner throughput: Dijkstra and A* queries per second on a 200×200 grid, 1,000 queries
batched, against networkx on the same queries -> `benchmarks/planners/result.{json,md}`.

The grid: random axis-aligned boxes (a cluttered floor, about 20 % blocked), 8-connected, no
corner cutting. Queries: random free start and goal cells. Timed, each after a compile run:

* `field`: `hrljax.nav.planners.distance_field` from each query's goal (navfn's Dijkstra
  over the whole grid), the cost read at the start, `lax.map` over the queries in batches;
* `astar` and `dijkstra`: `hrljax.nav.planners.best_first` with and without its
  heuristic, vmapped (each pop is an argmin over the 40,000 cells and a vmapped loop runs until
  its slowest query ends, so these are timed on the first `--open-set-queries` queries only);
* networkx 3's `dijkstra_path_length` and `astar_path_length` (octile heuristic) per query,
  on the first `--networkx-queries` queries (a Python loop; its rate does not depend on the
  batch).

Costs are checked against networkx's on every query both ran.

The JSON records the command, commit, CPU, stack and the load average at the start.

    python -m experiments.bench_planners [--queries 1000] [--size 200]
"""

from __future__ import annotations

import argparse
import json
import pathlib
import time

import jax
import jax.numpy as jnp
import networkx as nx
import numpy as np
from tqdm import tqdm

from experiments.report import with_provenance
from hrljax.nav import planners

OUT = pathlib.Path("benchmarks/planners")


def cluttered_grid(size: int, seed: int, n_boxes: int) -> np.ndarray:
    """bool [size, size] free cells: `n_boxes` random boxes of 2–12 cells a side blocked."""
    rng = np.random.default_rng(seed)
    free = np.ones((size, size), bool)
    for _ in range(n_boxes):
        r, c = rng.integers(0, size, 2)
        h, w = rng.integers(2, 13, 2)
        free[r:r + h, c:c + w] = False
    return free


def graph(free: np.ndarray) -> nx.Graph:
    """networkx graph of the planners' moves (as in tests/nav/test_planners.py)."""
    H, W = free.shape
    g = nx.Graph()
    for r, c in zip(*np.nonzero(free)):
        for dr, dc in planners._MOVES8:
            rr, cc = r + dr, c + dc
            if 0 <= rr < H and 0 <= cc < W and free[rr, cc] and (not (dr and dc) or (free[r + dr, c] and free[r, c + dc])):
                g.add_edge((int(r), int(c)), (int(rr), int(cc)), weight=float(np.hypot(dr, dc)))
    return g


def nx_length(fn, g: nx.Graph, s, e, **kw) -> float:
    """networkx's path length from cell `s` to `e`, inf without a path."""
    try:
        return fn(g, tuple(s), tuple(e), **kw)
    except (nx.NetworkXNoPath, nx.NodeNotFound):
        return float("inf")


def timed(fn, *args) -> tuple[float, object]:
    out = jax.block_until_ready(fn(*args))
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    return time.perf_counter() - t0, out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--size", type=int, default=200)
    p.add_argument("--queries", type=int, default=1000)
    p.add_argument("--open-set-queries", type=int, default=10)
    p.add_argument("--networkx-queries", type=int, default=200)
    p.add_argument("--batch", type=int, default=100, help="queries per lax.map batch of the field")
    p.add_argument("--out", type=pathlib.Path, default=OUT)
    args = p.parse_args(argv)
    free = cluttered_grid(args.size, 0, args.size * args.size // 400)
    rng = np.random.default_rng(1)
    cells = np.argwhere(free)
    q = cells[rng.integers(0, len(cells), (args.queries, 2))].astype(np.int32)   # [Q, start/goal, 2]
    f = jnp.asarray(free)
    starts, goals = jnp.asarray(q[:, 0]), jnp.asarray(q[:, 1])

    field = jax.jit(lambda s, g: jax.lax.map(lambda sg: planners.distance_field(f, sg[1])[sg[0][0], sg[0][1]],
                                             (s, g), batch_size=args.batch))
    k = args.open_set_queries
    astar = jax.jit(jax.vmap(lambda s, g: planners.astar(f, s, g).cost))
    dijk = jax.jit(jax.vmap(lambda s, g: planners.dijkstra(f, s, g).cost))
    results = {}
    with tqdm(total=5, desc="planners") as bar:
        t, c_field = timed(field, starts, goals)
        results["field"] = (t, args.queries)
        bar.update()
        t, c_astar = timed(astar, starts[:k], goals[:k])
        results["astar"] = (t, k)
        bar.update()
        t, c_dijk = timed(dijk, starts[:k], goals[:k])
        results["dijkstra"] = (t, k)
        bar.update()
        g = graph(free)
        t0 = time.perf_counter()
        m = args.networkx_queries
        nx_d = [nx_length(nx.dijkstra_path_length, g, s, e) for s, e in q[:m].tolist()]
        results["networkx_dijkstra"] = (time.perf_counter() - t0, m)
        bar.update()

        def octile(a, b):
            d = sorted((abs(a[0] - b[0]), abs(a[1] - b[1])))
            return d[1] + (np.sqrt(2) - 1) * d[0]

        t0 = time.perf_counter()
        nx_a = [nx_length(nx.astar_path_length, g, s, e, heuristic=octile) for s, e in q[:m].tolist()]
        results["networkx_astar"] = (time.perf_counter() - t0, m)
        bar.update()
    nx_d = np.array(nx_d)

    def same(c):
        c = np.asarray(c)[:len(nx_d)]
        return bool(np.allclose(c, nx_d[:len(c)], rtol=1e-4) and np.array_equal(np.isinf(c), np.isinf(nx_d[:len(c)])))

    agree = {name: same(c)
             for name, c in (("field", c_field), ("astar", c_astar), ("dijkstra", c_dijk), ("networkx_astar", nx_a))}
    rate = {name: n / t for name, (t, n) in results.items()}
    out = {"grid": [args.size, args.size], "connectivity": 8, "blocked_fraction": float(1 - free.mean()),
           "queries": args.queries, "queries_per_s": rate, "seconds": {k_: t for k_, (t, _) in results.items()},
           "queries_timed": {k_: n for k_, (_, n) in results.items()}, "costs_equal_networkx": agree,
           "speedup_field_vs_networkx_dijkstra": rate["field"] / rate["networkx_dijkstra"],
           "speedup_astar_vs_networkx_astar": rate["astar"] / rate["networkx_astar"],
           "unreachable_queries_of_networkx_set": int(np.isinf(nx_d).sum())}
    out = with_provenance("experiments.bench_planners", out)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "result.json").write_text(json.dumps(out, indent=2) + "\n")
    prov = out["provenance"]
    rows = "\n".join(f"| {k_} | {results[k_][1]} | {results[k_][0]:.3f} | {rate[k_]:.1f} |" for k_ in results)
    (args.out / "result.md").write_text(
        f"# Planner throughput ({args.size}×{args.size} grid, 8-connected, {args.queries} queries)\n\n"
        f"Made by `{prov['command']}` at commit `{prov['commit']}`; CPU: {prov['cpu']}; "
        f"stack: {prov['versions']}; load average at start {prov['loadavg'][0]:.2f}.\n\n"
        "| planner | queries timed | seconds | queries/s |\n|---|---|---|---|\n" + rows +
        f"\n\nField vs networkx Dijkstra: {out['speedup_field_vs_networkx_dijkstra']:.1f}×; "
        f"open-set A* vs networkx A*: {out['speedup_astar_vs_networkx_astar']:.2f}×. "
        f"Costs equal networkx's: {agree}.\n")
    print(json.dumps({"queries_per_s": rate, "agree": agree}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
