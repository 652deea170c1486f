"""The one manager interface every hierarchy in hrljax plugs into.

A hierarchical rollout is a nested `lax.scan` (`hrljax.agents.hrl.hiro`): the outer scan
makes one manager decision per env every `c` steps, the inner scan runs the `c` worker
steps. Three kinds of manager fit the same `Manager` tuple of pure functions:

* learned goal-setters (HIRO's TD3 manager, the DQN manager over grid goals): `propose` gives
  relative goals [B, goal_size] and `learn` trains on the finished `Segment`;
* deterministic goal-setters (random, pheromone, their blend): `learn` only updates memory;
* selectors and rules (HDDPG / HPPO, the hybrid controller's switch): `propose` gives a
  worker index per env, carried in a [B, 1] float "goal" (`selection`).

Shapes: B envs, `obs_dim` the env's observation size, `goal_size` the env's
`Hierarchy.goal_size`, `act_dim` the worker's action size, `c` steps per decision.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class Segment:
    """One manager decision's experience per env, leaves [B, ...] (the manager's transition).

    A segment runs from the decision to `c` steps later or to the end of the episode it
    started in, whichever is first (`mask` marks its steps). When an episode ends inside a
    segment the env resets and the manager is asked again for the new episode; those remaining
    steps belong to no segment.
    """

    obs: jax.Array
    """float32 [B, obs_dim] — observation at the decision."""
    goal: jax.Array
    """float32 [B, goal_size] — the goal (goal units) or worker index the manager chose."""
    reward: jax.Array
    """float32 [B] — sum of the env rewards of the segment's steps."""
    next_obs: jax.Array
    """float32 [B, obs_dim] — observation at the segment's end (the true final one if it ended
    the episode)."""
    terminal: jax.Array
    """float32 [B] — 1 where the episode truly terminated inside the segment (not truncation)."""
    done: jax.Array
    """float32 [B] — 1 where the episode ended inside the segment for any reason."""
    worker_obs: jax.Array
    """float32 [B, c, obs_dim] — observation before each worker step."""
    worker_action: jax.Array
    """float32 [B, c, act_dim] — the worker's normalised action in [−1, 1] at each step."""
    mask: jax.Array
    """float32 [B, c] — 1 for the steps that belong to the segment."""
    episode_return: jax.Array
    """float32 [B] — return of the whole episode where `done` (else the running return)."""


class Manager(NamedTuple):
    """A manager as pure functions over its own state pytree (parameters, buffers, memory)."""

    init: Callable[[jax.Array], Any]
    """`init(key) -> manager state`."""
    propose: Callable[[Any, jax.Array, jax.Array, jax.Array], jax.Array]
    """`propose(mstate, obs [B, obs_dim], key, steps int32 []) -> goal [B, goal_size]`:
    the training-time choice (exploring, e.g. random during warm-up)."""
    act: Callable[[Any, jax.Array, jax.Array], jax.Array]
    """`act(mstate, obs [B, obs_dim], key) -> goal [B, goal_size]`: the evaluation-time
    choice (greedy for learned managers; `key` is used only by stochastic ones)."""
    learn: Callable[[Any, Segment, Any, jax.Array, jax.Array], tuple[Any, dict]]
    """`learn(mstate, segment, worker, key, steps) -> (mstate, logs)` after every segment;
    `worker` is the worker's `WorkerView` (for off-policy correction), `logs` a dict
    of float32 [] scalars (the same keys on every call)."""
    learns: bool = True
    """False for deterministic managers: their `learn` only updates memory."""
    heads: Any = None
    """`hrljax.attacks.Heads` over the manager state, what a gradient attack
    differentiates (a TD3 manager's actor and critic, a DQN manager's Q-values, a selector's
    actor or logits); None for deterministic managers (nothing to differentiate)."""


class WorkerView(NamedTuple):
    """What a manager may know of the worker: its deterministic policy."""

    act: Callable[[jax.Array, jax.Array], jax.Array]
    """`act(obs [..., obs_dim], goal [..., goal_size]) -> normalised action [..., act_dim]`."""


def no_learning(mstate: Any, segment: Segment, worker: WorkerView, key: jax.Array, steps: jax.Array):
    """`learn` of a manager with nothing to learn."""
    return mstate, {}


def selection(index: jax.Array) -> jax.Array:
    """A worker index int32 [B] as a selector's "goal" float32 [B, 1]."""
    return jnp.asarray(index, jnp.float32)[..., None]


def selected(goal: jax.Array) -> jax.Array:
    """The worker index int32 [B] carried in a selector's "goal" float32 [B, 1]."""
    return jnp.round(goal[..., 0]).astype(jnp.int32)
