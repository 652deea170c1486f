"""The dissertation's deterministic pheromone manager and its blend with random goals (docs/studies/hrl.md).

The **pheromone manager** remembers the `top_k` best episodes seen so far — their state
sequences on the goal dimensions, ranked by episode return — and steers each env along them.
At an observation whose goal-dims part is `p`, every stored episode `j` (only filled slots
count) offers the successor of its state closest to `p`:

    t_j = argmin_t ‖X^j_t − p‖₂   (over its first `len_j` states)
    y_j = X^j_{min(t_j + c, len_j − 1)}   (past the episode's end: its last state)

and the goal is their return-weighted mean, made relative (hrljax goals are relative: the worker
aims for `obs[goal_dims] + g`) and clipped to the goal space:

    g = clip(Σ_j w_j y_j − p, low, high),   w_j = (R_j − min_valid R + 1) / Σ_i (R_i − min_valid R + 1).

The dissertation writes `g = k·Σ_j R_j·x^j_{t+c}` with `k` normalising the weights; raw returns
can be negative or of mixed sign (Point rewards are negative distances), which would make such
weights meaningless, so the returns are shifted to start at 1: the worst stored episode gets
weight ∝ 1 and better ones proportionally more (equal returns give the plain mean). With an
empty memory the goal is uniform in the goal space.

The **blend** (the dissertation's future work, eq. 5.1) explores early and follows the memory
later: `g = clip((1 − ε_t)·pheromone + ε_t·U(low, high))` with `ε_t = max(0, 1 − t / T)`
decaying linearly from 1 to 0 over `T = blend_decay_steps` env steps. Evaluation (`act`)
uses ε = 0, the pure pheromone goal.

The memory is updated by `learn` after every manager `Segment`:
each env's running trajectory is extended by the segment's steps; when its episode ends, the
final state is appended and the trajectory offered to the top-k memory. Nothing is trained
(`learns=False`). All functions are pure and safe under `jit`, `vmap` and `lax.scan`.

Shapes: B envs, K = `top_k`, L = `max_episode_length + 1` stored states per episode (an
episode of T steps visits T + 1 states), G = `goal_size`, c = `segment_steps`.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from hrljax.agents.hrl.protocol import Manager, Segment, WorkerView
from hrljax.envs.base import Bounds, Hierarchy


@dataclasses.dataclass(frozen=True)
class PheromoneConfig:
    """Sizes of a pheromone manager; the defaults follow the dissertation (the HRL adversarial study §3.6)."""

    num_envs: int
    """B: environments the trainer runs in parallel (one running trajectory each)."""
    segment_steps: int
    """c: env steps per manager decision; the goal is the stored state c steps ahead."""
    max_episode_length: int
    """Longest episode [env steps]; each trajectory stores up to `max_episode_length + 1`
    states and drops any beyond that."""
    top_k: int = 5
    """K: best episodes kept in memory (dissertation: 5)."""
    blend_decay_steps: int | None = None
    """T: env steps over which the blend's ε decays linearly from 1 to 0; None for the pure
    pheromone manager."""

    def __post_init__(self):
        for name in ("num_envs", "segment_steps", "max_episode_length", "top_k", "blend_decay_steps"):
            value = getattr(self, name)
            if name == "blend_decay_steps" and value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")

    @property
    def max_len(self) -> int:
        """L: stored states per episode, `max_episode_length + 1`."""
        return self.max_episode_length + 1


@struct.dataclass
class PheromoneState:
    """The pheromone manager's memory and the envs' running trajectories (positions on the goal
    dimensions, in observation units)."""

    memory: jax.Array
    """float32 [K, L, G] — stored episodes' states; rows at and past `memory_len` are unused."""
    memory_len: jax.Array
    """int32 [K] — number of valid states of each stored episode (0 for an empty slot)."""
    memory_return: jax.Array
    """float32 [K] — return of each stored episode (−inf for an empty slot)."""
    filled: jax.Array
    """bool [K] — whether a slot holds an episode."""
    current: jax.Array
    """float32 [B, L, G] — each env's trajectory of the episode in progress."""
    current_len: jax.Array
    """int32 [B] — number of valid states in `current`."""


def init_state(config: PheromoneConfig, goal_size: int) -> PheromoneState:
    """An empty memory and empty running trajectories."""
    k, length, b = config.top_k, config.max_len, config.num_envs
    return PheromoneState(
        memory=jnp.zeros((k, length, goal_size), jnp.float32),
        memory_len=jnp.zeros((k,), jnp.int32),
        memory_return=jnp.full((k,), -jnp.inf, jnp.float32),
        filled=jnp.zeros((k,), bool),
        current=jnp.zeros((b, length, goal_size), jnp.float32),
        current_len=jnp.zeros((b,), jnp.int32),
    )


def uniform_goal(key: jax.Array, shape: tuple[int, ...], bounds: Bounds) -> jax.Array:
    """Goals float32 [*shape] (last axis G) drawn uniformly in `bounds`."""
    return jax.random.uniform(key, shape, jnp.float32, bounds.low, bounds.high)


def pheromone_weights(state: PheromoneState) -> jax.Array:
    """Weights float32 [K] of the stored episodes: `R_j − min_valid R + 1` normalised to sum 1
    over the valid (filled, non-empty) slots, 0 elsewhere; all 0 when none is valid."""
    valid = state.filled & (state.memory_len > 0)
    lowest = jnp.min(jnp.where(valid, state.memory_return, jnp.inf))
    raw = jnp.where(valid, state.memory_return - lowest + 1.0, 0.0)
    total = jnp.sum(raw)
    return jnp.where(total > 0, raw / jnp.where(total > 0, total, 1.0), 0.0)


def pheromone_goal(state: PheromoneState, position: jax.Array, segment_steps: int, bounds: Bounds,
                   key: jax.Array | None = None) -> jax.Array:
    """The pheromone manager's relative goal float32 [..., G] (see the module docstring).

    Args:
      state: the memory (only `memory`, `memory_len`, `memory_return`, `filled` are read).
      position: float32 [..., G] — current positions `p` on the goal dims [observation units].
      segment_steps: c, how far along a stored episode the successor is taken [env steps].
      bounds: the goal space the goal is clipped to.
      key: draws the uniform goal used while the memory is empty; None gives the zero goal
        (clipped to `bounds`) instead.

    Returns:
      `clip(Σ_j w_j X^j[min(t_j + c, len_j − 1)] − p, low, high)`, or the empty-memory goal.
    """
    position = jnp.asarray(position, jnp.float32)
    length = state.memory.shape[1]
    diff = state.memory - position[..., None, None, :]                         # [..., K, L, G]
    dist = jnp.sum(diff * diff, axis=-1)                                       # [..., K, L]
    in_episode = jnp.arange(length) < state.memory_len[:, None]                # [K, L]
    closest = jnp.argmin(jnp.where(in_episode, dist, jnp.inf), axis=-1)        # [..., K]
    ahead = jnp.minimum(closest + segment_steps, jnp.maximum(state.memory_len - 1, 0))
    successor = state.memory[jnp.arange(state.memory.shape[0]), ahead]        # [..., K, G]
    weights = pheromone_weights(state)                                         # [K]
    target = jnp.einsum("k,...kg->...g", weights, successor)
    goal = jnp.clip(target - position, bounds.low, bounds.high)
    if key is None:
        empty = jnp.clip(jnp.zeros_like(position), bounds.low, bounds.high)
    else:
        empty = uniform_goal(key, position.shape, bounds)
    return jnp.where(jnp.any(weights > 0), goal, empty)


def blend_epsilon(steps: jax.Array, decay_steps: int) -> jax.Array:
    """The blend's ε float32 []: `max(0, 1 − steps / decay_steps)`, 1 at step 0."""
    return jnp.clip(1.0 - jnp.asarray(steps, jnp.float32) / decay_steps, 0.0, 1.0)


def blend_goal(pheromone: jax.Array, epsilon: jax.Array, key: jax.Array, bounds: Bounds) -> jax.Array:
    """`clip((1 − ε)·pheromone + ε·U(low, high), low, high)` float32 [..., G] (eq. 5.1); exactly
    `pheromone` (already in `bounds`) once ε = 0."""
    noise = uniform_goal(key, pheromone.shape, bounds)
    mixed = jnp.clip((1.0 - epsilon) * pheromone + epsilon * noise, bounds.low, bounds.high)
    return jnp.where(epsilon > 0, mixed, pheromone)


def _append(buffer: jax.Array, length: jax.Array, rows: jax.Array, mask: jax.Array):
    """Appends the masked `rows` [n, G] to one trajectory `buffer` [L, G] of `length` int32 [],
    in order, dropping those past L; returns the new `(buffer, length)`."""
    capacity = buffer.shape[0]
    keep = mask > 0
    index = length + jnp.cumsum(keep.astype(jnp.int32)) - 1
    index = jnp.where(keep & (index < capacity), index, capacity)               # capacity: dropped
    buffer = buffer.at[index].set(rows, mode="drop")
    return buffer, jnp.minimum(length + jnp.sum(keep.astype(jnp.int32)), capacity)


def _offer(state: PheromoneState, trajectory: jax.Array, length: jax.Array, ret: jax.Array,
           done: jax.Array) -> PheromoneState:
    """Puts one finished episode (`trajectory` [L, G], `length` int32 [], return `ret` []) in
    the worst slot if `done` and the slot is empty or holds a strictly lower return."""
    worst = jnp.argmin(jnp.where(state.filled, state.memory_return, -jnp.inf))
    replace = done & (~state.filled[worst] | (ret > state.memory_return[worst]))
    return state.replace(
        memory=state.memory.at[worst].set(jnp.where(replace, trajectory, state.memory[worst])),
        memory_len=state.memory_len.at[worst].set(jnp.where(replace, length, state.memory_len[worst])),
        memory_return=state.memory_return.at[worst].set(
            jnp.where(replace, ret, state.memory_return[worst])),
        filled=state.filled.at[worst].set(state.filled[worst] | replace),
    )


def update_memory(state: PheromoneState, segment: Segment, goal_dims: tuple[int, ...]) -> PheromoneState:
    """Extends every env's trajectory by `segment` and files the episodes that ended in it.

    The masked steps of `segment.worker_obs` [B, c, obs_dim] are appended (their goal dims);
    where `segment.done` [B] the final position (`segment.next_obs` [B, obs_dim]) is appended
    too and the trajectory, with `segment.episode_return` [B], is offered to the top-k memory —
    env by env in a `lax.scan`, so several episodes ending together all compete — before that
    env's trajectory is emptied. Trajectories longer than L keep their first L states.
    """
    d = np.asarray(goal_dims)
    batch = state.current.shape[0]
    if segment.worker_obs.shape[0] != batch:
        raise ValueError(f"segment has {segment.worker_obs.shape[0]} envs but the pheromone manager "
                         f"was made for num_envs={batch}")
    done = segment.done > 0
    current, current_len = jax.vmap(_append)(state.current, state.current_len,
                                             segment.worker_obs[..., d], segment.mask)
    current, current_len = jax.vmap(_append)(current, current_len, segment.next_obs[:, d][:, None, :],
                                             done[:, None].astype(jnp.float32))

    def offer(memory_state, episode):
        return _offer(memory_state, *episode), None

    state, _ = jax.lax.scan(offer, state, (current, current_len,
                                           jnp.asarray(segment.episode_return, jnp.float32), done))
    return state.replace(current=current, current_len=jnp.where(done, 0, current_len))


def memory_logs(state: PheromoneState) -> dict[str, jax.Array]:
    """`pheromone_best_return` (0 while empty) and `pheromone_filled` (slots in use), float32 []."""
    best = jnp.max(jnp.where(state.filled, state.memory_return, -jnp.inf))
    return {
        "pheromone_best_return": jnp.where(jnp.any(state.filled), best, 0.0).astype(jnp.float32),
        "pheromone_filled": jnp.sum(state.filled).astype(jnp.float32),
    }


def make_pheromone_manager(hierarchy: Hierarchy, num_envs: int, segment_steps: int, max_episode_length: int,
                           top_k: int = 5, blend_decay_steps: int | None = None) -> Manager:
    """The pheromone `Manager`, or the pheromone–random blend
    when `blend_decay_steps` is given (see `PheromoneConfig` for the arguments).

    `propose` gives the pheromone goal (the blend: mixed with a uniform goal, ε decaying with
    `steps`); `act` always gives the pure pheromone goal (ε = 0). Both draw a uniform goal
    while the memory is empty. `learn` updates the memory and logs `pheromone_best_return`
    and `pheromone_filled`.
    """
    if not isinstance(hierarchy, Hierarchy):
        raise ValueError(f"hierarchy must be a Hierarchy (the env's goal space), got {hierarchy!r}")
    config = PheromoneConfig(num_envs=num_envs, segment_steps=segment_steps,
                             max_episode_length=max_episode_length, top_k=top_k,
                             blend_decay_steps=blend_decay_steps)
    dims = np.asarray(hierarchy.goal_dims)
    bounds = hierarchy.goal_bounds

    def init(key: jax.Array) -> PheromoneState:
        return init_state(config, hierarchy.goal_size)

    def act(mstate: PheromoneState, obs: jax.Array, key: jax.Array) -> jax.Array:
        return pheromone_goal(mstate, obs[..., dims], config.segment_steps, bounds, key)

    def propose(mstate: PheromoneState, obs: jax.Array, key: jax.Array, steps: jax.Array) -> jax.Array:
        if config.blend_decay_steps is None:
            return act(mstate, obs, key)
        empty_key, blend_key = jax.random.split(key)
        goal = act(mstate, obs, empty_key)
        return blend_goal(goal, blend_epsilon(steps, config.blend_decay_steps), blend_key, bounds)

    def learn(mstate: PheromoneState, segment: Segment, worker: WorkerView, key: jax.Array,
              steps: jax.Array) -> tuple[PheromoneState, dict[str, jax.Array]]:
        mstate = update_memory(mstate, segment, hierarchy.goal_dims)
        return mstate, memory_logs(mstate)

    return Manager(init=init, propose=propose, act=act, learn=learn, learns=False)
