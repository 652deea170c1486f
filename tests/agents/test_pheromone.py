"""The pheromone manager and its random blend (docs/studies/hrl.md) against hand-computed goals and memories."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hrljax.agents.hrl.pheromone import (
    PheromoneState,
    make_pheromone_manager,
    pheromone_goal,
    pheromone_weights,
)
from hrljax.agents.hrl.protocol import Segment, WorkerView
from hrljax.envs.base import Bounds, Hierarchy

HIERARCHY = Hierarchy(goal_dims=(0, 1), goal_bounds=Bounds(low=(-1.5, -1.5), high=(3.5, 3.5)))
BOUNDS = HIERARCHY.goal_bounds
WIDE = Bounds(low=(-100.0, -100.0), high=(100.0, 100.0))   # never clips the hand-built goals
OBS_DIM, B, C, MAX_EPISODE = 4, 2, 3, 6                     # L = MAX_EPISODE + 1 = 7
WORKER = WorkerView(act=lambda obs, goal: jnp.zeros(obs.shape[:-1] + (1,)))
KEY = jax.random.PRNGKey(0)


def _manager(top_k: int = 3, blend_decay_steps: int | None = None):
    return make_pheromone_manager(HIERARCHY, num_envs=B, segment_steps=C, max_episode_length=MAX_EPISODE,
                                  top_k=top_k, blend_decay_steps=blend_decay_steps)


def _memory(episodes: list[tuple[list, float] | None], length: int = MAX_EPISODE + 1,
            pad: float = 0.0) -> PheromoneState:
    """A state whose memory holds `episodes` (positions, return) or None for an empty slot; unused
    rows are filled with `pad` so that tests can check they are ignored."""
    k = len(episodes)
    memory = np.full((k, length, 2), pad, np.float32)
    lens, rets, filled = np.zeros(k, np.int32), np.full(k, -np.inf, np.float32), np.zeros(k, bool)
    for j, ep in enumerate(episodes):
        if ep is None:
            continue
        positions, ret = ep
        memory[j, :len(positions)] = positions
        lens[j], rets[j], filled[j] = len(positions), ret, True
    return PheromoneState(memory=jnp.asarray(memory), memory_len=jnp.asarray(lens),
                          memory_return=jnp.asarray(rets), filled=jnp.asarray(filled),
                          current=jnp.zeros((B, length, 2)), current_len=jnp.zeros((B,), jnp.int32))


def _reference_goal(state: PheromoneState, position: np.ndarray, c: int, bounds: Bounds) -> np.ndarray:
    """The module docstring's formula, one position at a time in plain numpy."""
    memory, lens = np.asarray(state.memory), np.asarray(state.memory_len)
    rets, filled = np.asarray(state.memory_return), np.asarray(state.filled)
    valid = [j for j in range(len(lens)) if filled[j]]
    lowest = min(rets[j] for j in valid)
    weights = {j: rets[j] - lowest + 1.0 for j in valid}
    total = sum(weights.values())
    target = np.zeros(2)
    for j in valid:
        t = int(np.argmin(np.linalg.norm(memory[j, :lens[j]] - position, axis=-1)))
        target += weights[j] / total * memory[j, min(t + c, lens[j] - 1)]
    return np.clip(target - position, bounds.low, bounds.high)


EP_X = ([[0, 0], [1, 0], [2, 0], [3, 0]], -10.0)             # 4 states along x, return −10
EP_Y = ([[0, 1], [0, 2], [0, 3], [0, 4], [0, 5]], -5.0)      # 5 states along y, return −5


def test_goal_is_the_return_weighted_successor_minus_position():
    # Padding rows sit exactly at the query point and an empty slot too: both must be ignored.
    state = _memory([EP_X, None, EP_Y], pad=0.9)
    position = np.array([[0.9, 0.1], [2.9, 0.0]], np.float32)
    goal = np.asarray(pheromone_goal(state, position, 2, WIDE))
    # Weights: R − min R + 1 → EP_X 1, EP_Y 6, normalised to 1/7, 6/7.
    np.testing.assert_allclose(np.asarray(pheromone_weights(state)), [1 / 7, 0, 6 / 7], atol=1e-6)
    # (0.9, 0.1): EP_X closest t=1 → X[3] = (3, 0); EP_Y closest t=0 → Y[2] = (0, 3).
    expected0 = (np.array([3, 0]) + 6 * np.array([0, 3])) / 7 - position[0]
    # (2.9, 0): EP_X closest t=3, t+c=5 runs past the end → its last state X[3] = (3, 0);
    # EP_Y closest t=0 → Y[2] = (0, 3).
    expected1 = (np.array([3, 0]) + 6 * np.array([0, 3])) / 7 - position[1]
    np.testing.assert_allclose(goal, np.stack([expected0, expected1]), atol=1e-5)


def test_goal_matches_the_reference_and_clips():
    state = _memory([EP_X, EP_Y, ([[5, 5], [4, 4], [-3, 2]], 2.0)])
    positions = np.asarray(jax.random.uniform(KEY, (16, 2), minval=-6.0, maxval=6.0))
    for bounds in (WIDE, BOUNDS):
        goal = np.asarray(pheromone_goal(state, positions, C, bounds))
        expected = np.stack([_reference_goal(state, p, C, bounds) for p in positions])
        np.testing.assert_allclose(goal, expected, atol=1e-5)


def test_equal_returns_give_the_plain_mean():
    state = _memory([([[0, 0], [2, 2]], 3.0), ([[0, 0], [4, 0]], 3.0)])
    goal = pheromone_goal(state, jnp.zeros((1, 2)), 1, WIDE)
    np.testing.assert_allclose(np.asarray(goal), [[3.0, 1.0]], atol=1e-6)


def test_empty_memory_gives_uniform_goals_in_bounds():
    manager = _manager()
    mstate = manager.init(KEY)
    obs = jax.random.normal(KEY, (64, OBS_DIM)) * 10
    goal = manager.propose(mstate, obs, jax.random.PRNGKey(1), jnp.int32(0))
    assert goal.shape == (64, 2)
    assert bool(jnp.all(BOUNDS.contains(goal)))
    assert float(jnp.std(goal)) > 0.5                         # spread over the box, not a constant
    assert not np.allclose(goal, manager.act(mstate, obs, jax.random.PRNGKey(2)))
    zero = pheromone_goal(mstate, obs[:, :2], C, BOUNDS)      # no key: the zero goal
    np.testing.assert_array_equal(np.asarray(zero), np.zeros((64, 2)))


def _segment(positions, mask, done, episode_return, final) -> Segment:
    """A B-env Segment whose worker obs have goal dims `positions` [B, c, 2] (other dims noise)."""
    positions = np.asarray(positions, np.float32)
    extra = np.full(positions.shape[:-1] + (OBS_DIM - 2,), 7.0, np.float32)
    worker_obs = np.concatenate([positions, extra], axis=-1)
    next_obs = np.concatenate([np.asarray(final, np.float32), np.full((B, OBS_DIM - 2), 7.0)], axis=-1)
    zeros = np.zeros(B, np.float32)
    return Segment(obs=jnp.asarray(worker_obs[:, 0]), goal=jnp.zeros((B, 2)), reward=jnp.asarray(zeros),
                   next_obs=jnp.asarray(next_obs, jnp.float32), terminal=jnp.asarray(zeros),
                   done=jnp.asarray(done, jnp.float32), worker_obs=jnp.asarray(worker_obs),
                   worker_action=jnp.zeros((B, C, 1)), mask=jnp.asarray(mask, jnp.float32),
                   episode_return=jnp.asarray(episode_return, jnp.float32))


def _jit_learn(manager):
    """`manager.learn` under jit, with the worker (functions, not arrays) closed over."""
    return jax.jit(lambda mstate, segment, key, steps: manager.learn(mstate, segment, WORKER, key, steps))


def _run(manager, mstate, segment):
    return _jit_learn(manager)(mstate, segment, KEY, jnp.int32(0))


def test_learn_accumulates_trajectories_and_stores_finished_episodes():
    manager = _manager(top_k=2)
    learn = _jit_learn(manager)
    mstate = manager.init(KEY)
    seg = _segment([[[0, 0], [1, 0], [2, 0]], [[10, 10], [11, 10], [12, 10]]], [[1, 1, 1], [1, 1, 1]],
                   [0, 0], [0.0, 0.0], [[3, 0], [13, 10]])
    mstate, logs = learn(mstate, seg, KEY, jnp.int32(0))
    np.testing.assert_array_equal(np.asarray(mstate.current_len), [3, 3])
    np.testing.assert_array_equal(np.asarray(mstate.current[1, :3]), [[10, 10], [11, 10], [12, 10]])
    assert float(logs["pheromone_filled"]) == 0.0 and float(logs["pheromone_best_return"]) == 0.0
    # Env 0 ends after 2 of the 3 steps (the third row is masked out); its final state is appended.
    seg = _segment([[[3, 0], [4, 0], [99, 99]], [[13, 10], [14, 10], [15, 10]]], [[1, 1, 0], [1, 1, 1]],
                   [1, 0], [-4.0, -1.0], [[5, 0], [16, 10]])
    mstate, logs2 = learn(mstate, seg, KEY, jnp.int32(0))
    assert set(logs2) == set(logs) and all(v.dtype == jnp.float32 and v.shape == () for v in logs2.values())
    np.testing.assert_array_equal(np.asarray(mstate.current_len), [0, 6])
    np.testing.assert_array_equal(np.asarray(mstate.filled), [True, False])
    np.testing.assert_array_equal(np.asarray(mstate.memory_len), [6, 0])
    np.testing.assert_array_equal(np.asarray(mstate.memory[0, :6]), [[i, 0] for i in range(6)])
    assert float(mstate.memory_return[0]) == -4.0
    assert float(logs2["pheromone_filled"]) == 1.0 and float(logs2["pheromone_best_return"]) == -4.0
    # Env 1 runs past L = 7 states: the first 7 are kept.
    seg = _segment([[[0, 0]] * 3, [[16, 10], [17, 10], [18, 10]]], [[1, 1, 1], [1, 1, 1]],
                   [0, 1], [0.0, -2.0], [[0, 0], [19, 10]])
    mstate, _ = learn(mstate, seg, KEY, jnp.int32(0))
    np.testing.assert_array_equal(np.asarray(mstate.current_len), [3, 0])
    np.testing.assert_array_equal(np.asarray(mstate.memory_len), [6, 7])
    np.testing.assert_array_equal(np.asarray(mstate.memory[1]), [[10 + i, 10] for i in range(7)])


def _full(returns) -> PheromoneState:
    """A memory with one one-state episode per return, at (j, j)."""
    return _memory([([[j, j]], r) for j, r in enumerate(returns)])


def _ending(returns, done=(1, 1)) -> Segment:
    """Both envs run 3 steps at (20 + b, ·) and end where `done` with `returns`."""
    positions = [[[20 + b, t] for t in range(C)] for b in range(B)]
    return _segment(positions, np.ones((B, C)), done, returns, [[20 + b, C] for b in range(B)])


def test_higher_return_replaces_the_worst_lower_does_not():
    manager = _manager(top_k=3)
    mstate, _ = _run(manager, _full([5.0, 2.0, 3.0]), _ending([4.0, 0.0], done=(1, 0)))
    np.testing.assert_array_equal(np.asarray(mstate.memory_return), [5.0, 4.0, 3.0])
    np.testing.assert_array_equal(np.asarray(mstate.memory_len), [1, 4, 1])
    np.testing.assert_array_equal(np.asarray(mstate.memory[1, :4]), [[20, 0], [20, 1], [20, 2], [20, 3]])
    np.testing.assert_array_equal(np.asarray(mstate.current_len), [0, 3])
    before = _full([5.0, 2.0, 3.0])
    mstate, _ = _run(manager, before, _ending([1.0, 2.0]))      # 1 < 2 and a tie are both rejected
    for name in ("memory", "memory_len", "memory_return", "filled"):
        np.testing.assert_array_equal(np.asarray(getattr(mstate, name)), np.asarray(getattr(before, name)))
    np.testing.assert_array_equal(np.asarray(mstate.current_len), [0, 0])


def test_envs_ending_together_are_all_considered():
    manager = _manager(top_k=3)
    mstate, _ = _run(manager, _full([5.0, 2.0, 1.0]), _ending([4.0, 3.0]))
    np.testing.assert_array_equal(np.asarray(mstate.memory_return), [5.0, 3.0, 4.0])
    np.testing.assert_array_equal(np.asarray(mstate.memory[2, 0]), [20, 0])   # env 0's episode
    np.testing.assert_array_equal(np.asarray(mstate.memory[1, 0]), [21, 0])   # env 1's episode
    mstate, logs = _run(manager, manager.init(KEY), _ending([-3.0, -1.0]))    # empty slots fill
    np.testing.assert_array_equal(np.asarray(mstate.filled), [True, True, False])
    assert float(logs["pheromone_best_return"]) == -1.0 and float(logs["pheromone_filled"]) == 2.0


def test_blend_is_random_at_first_and_pheromone_after_decay():
    decay = 100
    manager = _manager(blend_decay_steps=decay)
    mstate = _memory([EP_X, EP_Y, None])
    obs = jax.random.uniform(KEY, (32, OBS_DIM), minval=-1.0, maxval=4.0)
    propose = jax.jit(manager.propose)
    eager = manager.act(mstate, obs, KEY)
    np.testing.assert_array_equal(np.asarray(eager), np.asarray(pheromone_goal(mstate, obs[:, :2], C, BOUNDS)))
    pure = jax.jit(manager.act)(mstate, obs, KEY)
    early = propose(mstate, obs, jax.random.PRNGKey(3), jnp.int32(0))
    assert bool(jnp.all(BOUNDS.contains(early)))
    assert float(jnp.min(jnp.abs(early - pure))) > 0.0
    assert not np.allclose(early, propose(mstate, obs, jax.random.PRNGKey(4), jnp.int32(0)))
    for steps in (decay, 10 * decay):
        late = manager.propose(mstate, obs, jax.random.PRNGKey(5), jnp.int32(steps))
        np.testing.assert_array_equal(np.asarray(late), np.asarray(eager))   # op by op: bit-exact
        late = propose(mstate, obs, jax.random.PRNGKey(5), jnp.int32(steps))
        np.testing.assert_allclose(np.asarray(late), np.asarray(pure), atol=1e-6)  # XLA may fuse
    half = propose(mstate, obs, jax.random.PRNGKey(6), jnp.int32(decay // 2))
    noise = half - 0.5 * pure                                  # = 0.5·U where nothing clips
    assert bool(jnp.all(BOUNDS.contains(2 * noise)))
    plain = _manager()
    np.testing.assert_array_equal(np.asarray(plain.propose(mstate, obs, KEY, jnp.int32(0))), np.asarray(eager))


@pytest.mark.parametrize("blend", [None, 50])
def test_goals_stay_in_bounds_for_random_observations(blend):
    manager = _manager(blend_decay_steps=blend)
    far = ([[-30, 40], [25, -8], [60, 60], [-50, -50]], 1.0)
    mstate = _memory([EP_X, far, EP_Y])
    obs = jax.random.uniform(KEY, (256, OBS_DIM), minval=-20.0, maxval=20.0)
    for steps in (0, 25, 1_000):
        goal = manager.propose(mstate, obs, jax.random.PRNGKey(steps), jnp.int32(steps))
        assert bool(jnp.all(BOUNDS.contains(goal, atol=0.0)))
    assert bool(jnp.all(BOUNDS.contains(manager.act(mstate, obs, KEY), atol=0.0)))


def test_jit_and_vmap_over_seeds():
    manager = _manager(blend_decay_steps=10)
    keys = jax.random.split(KEY, 3)
    states = jax.jit(jax.vmap(manager.init))(keys)
    assert states.memory.shape == (3, 3, MAX_EPISODE + 1, 2) and states.current_len.shape == (3, B)
    segment = _ending([1.0, 2.0])
    learn = jax.jit(jax.vmap(lambda m, s, k, t: manager.learn(m, s, WORKER, k, t), in_axes=(0, None, 0, None)))
    states, logs = learn(states, segment, keys, jnp.int32(0))
    assert logs["pheromone_filled"].shape == (3,)
    np.testing.assert_array_equal(np.asarray(logs["pheromone_filled"]), [2.0, 2.0, 2.0])
    obs = jax.random.uniform(KEY, (B, OBS_DIM), minval=18.0, maxval=22.0)
    propose = jax.jit(jax.vmap(manager.propose, in_axes=(0, None, 0, None)))
    act = jax.jit(jax.vmap(manager.act, in_axes=(0, None, 0)))
    goals = propose(states, obs, keys, jnp.int32(20))
    single = jax.tree.map(lambda x: x[1], states)
    np.testing.assert_allclose(np.asarray(goals[1]), np.asarray(manager.propose(single, obs, keys[1], jnp.int32(20))),
                               atol=1e-6)
    np.testing.assert_allclose(np.asarray(act(states, obs, keys)), np.asarray(goals), atol=1e-6)
    assert bool(jnp.all(BOUNDS.contains(goals)))


@pytest.mark.parametrize("kwargs, name", [
    (dict(top_k=0), "top_k"), (dict(blend_decay_steps=0), "blend_decay_steps"),
    (dict(segment_steps=-1), "segment_steps"), (dict(num_envs=2.5), "num_envs"),
    (dict(max_episode_length=0), "max_episode_length"), (dict(hierarchy=None), "hierarchy"),
])
def test_bad_arguments_name_themselves(kwargs, name):
    args = dict(hierarchy=HIERARCHY, num_envs=B, segment_steps=C, max_episode_length=MAX_EPISODE)
    with pytest.raises(ValueError, match=name):
        make_pheromone_manager(**{**args, **kwargs})


def test_learn_rejects_a_segment_of_another_batch_size():
    manager, z = _manager(), jnp.zeros((3,))
    segment = Segment(obs=jnp.zeros((3, OBS_DIM)), goal=jnp.zeros((3, 2)), reward=z,
                      next_obs=jnp.zeros((3, OBS_DIM)), terminal=z, done=z,
                      worker_obs=jnp.zeros((3, C, OBS_DIM)), worker_action=jnp.zeros((3, C, 1)),
                      mask=jnp.ones((3, C)), episode_return=z)
    with pytest.raises(ValueError, match="num_envs=2"):
        manager.learn(manager.init(KEY), segment, WORKER, KEY, jnp.int32(0))
