"""Dijkstra, A* and the navfn distance field against networkx's shortest paths (the oracle)."""

import jax
import jax.numpy as jnp
import networkx as nx
import numpy as np
import pytest

from hrljax.nav import planners

MOVES = {4: planners._MOVES4, 8: planners._MOVES8}


def grid_graph(free: np.ndarray, connectivity: int) -> nx.Graph:
    """The planners' graph: free cells, unit straight moves, √2 diagonals without corner cutting."""
    H, W = free.shape
    g = nx.Graph()
    for r in range(H):
        for c in range(W):
            if not free[r, c]:
                continue
            g.add_node((r, c))
            for dr, dc in MOVES[connectivity]:
                rr, cc = r + dr, c + dc
                if not (0 <= rr < H and 0 <= cc < W) or not free[rr, cc]:
                    continue
                if dr and dc and not (free[r + dr, c] and free[r, c + dc]):
                    continue
                g.add_edge((r, c), (rr, cc), weight=np.sqrt(2.0) if dr and dc else 1.0)
    return g


def oracle(free, start, goal, connectivity) -> float:
    g = grid_graph(free, connectivity)
    try:
        return nx.dijkstra_path_length(g, tuple(start), tuple(goal))
    except (nx.NetworkXNoPath, nx.NodeNotFound):
        return float("inf")


def random_cases(seed: int, n: int, shape=(9, 11), density=0.3):
    rng = np.random.default_rng(seed)
    frees = rng.random((n, *shape)) > density
    starts = np.stack([rng.integers(0, shape[0], n), rng.integers(0, shape[1], n)], -1)
    goals = np.stack([rng.integers(0, shape[0], n), rng.integers(0, shape[1], n)], -1)
    frees[np.arange(n), starts[:, 0], starts[:, 1]] = True
    frees[np.arange(n), goals[:, 0], goals[:, 1]] = True
    return frees, starts.astype(np.int32), goals.astype(np.int32)


@pytest.fixture(scope="module", params=[4, 8])
def solved(request):
    """Costs and expansions of 40 random queries (vmapped over maps and queries) and their oracle."""
    conn = request.param
    frees, starts, goals = random_cases(conn, 40)
    frees[0, :, 5] = False                       # a wall: query 0 has its goal cut off
    starts[0], goals[0] = (0, 0), (8, 10)
    run = jax.jit(jax.vmap(lambda f, s, g: (planners.dijkstra(f, s, g, conn), planners.astar(f, s, g, conn),
                                            planners.distance_field(f, g, conn)[s[0], s[1]])))
    dij, ast, field = run(jnp.asarray(frees), jnp.asarray(starts), jnp.asarray(goals))
    truth = np.array([oracle(f, s, g, conn) for f, s, g in zip(frees, starts, goals)])
    return conn, frees, starts, goals, dij, ast, np.asarray(field), truth


def test_costs_equal_networkx(solved):
    _, _, _, _, dij, ast, field, truth = solved
    assert np.isinf(truth).any() and np.isfinite(truth).sum() >= 20   # both kinds of query occur
    for cost in (np.asarray(dij.cost), np.asarray(ast.cost), field):
        np.testing.assert_array_equal(np.isinf(cost), np.isinf(truth))
        fin = np.isfinite(truth)
        np.testing.assert_allclose(cost[fin], truth[fin], rtol=1e-5)


def test_unreachable_goal_is_no_path(solved):
    _, _, _, _, dij, ast, field, _ = solved
    assert dij.cost[0] == planners.NO_PATH and ast.cost[0] == planners.NO_PATH and np.isinf(field[0])


def test_astar_expands_no_more_than_dijkstra(solved):
    _, _, _, _, dij, ast, _, truth = solved
    fin = np.isfinite(truth)
    assert np.all(np.asarray(ast.expanded)[fin] <= np.asarray(dij.expanded)[fin])
    assert np.asarray(ast.expanded)[fin].sum() < np.asarray(dij.expanded)[fin].sum()


def test_paths_are_valid_and_as_long_as_the_cost(solved):
    conn, frees, starts, goals, dij, ast, _, truth = solved
    W = frees.shape[2]
    for i in np.flatnonzero(np.isfinite(truth))[:10]:
        f = jnp.asarray(frees[i])
        for path in (planners.extract_path(ast.parent[i], starts[i], goals[i], W, 120),
                     planners.descend(planners.distance_field(f, goals[i], conn), starts[i], 120, conn)):
            path = np.asarray(path)
            assert tuple(path[0]) == tuple(starts[i]) and tuple(path[-1]) == tuple(goals[i])
            assert frees[i][path[:, 0], path[:, 1]].all()
            step = np.abs(np.diff(path, axis=0))
            assert step.max() <= 1 and (conn == 8 or step.sum(1).max() <= 1)
            length = np.where(step.sum(1) == 2, np.sqrt(2.0), step.sum(1)).sum()
            np.testing.assert_allclose(length, truth[i], rtol=1e-5)


def test_blocked_start_and_bad_connectivity():
    free = jnp.ones((5, 5), bool).at[0, 0].set(False)
    assert planners.astar(free, jnp.array([0, 0]), jnp.array([4, 4])).cost == planners.NO_PATH
    with pytest.raises(ValueError, match="connectivity"):
        planners.dijkstra(free, jnp.array([1, 1]), jnp.array([4, 4]), connectivity=6)


def test_inflate_grows_obstacles_by_the_radius():
    occ = np.zeros((9, 9), bool)
    occ[4, 4] = True
    grown = np.asarray(planners.inflate(occ, 2.0))
    rr, cc = np.mgrid[:9, :9]
    np.testing.assert_array_equal(grown, (rr - 4) ** 2 + (cc - 4) ** 2 <= 4)
