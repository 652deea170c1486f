"""Transitions and a fixed-size circular replay buffer, all pure JAX (jit-, vmap- and scan-safe).

A `Transition` is built from an env `State` pair by
`transition`; under `AutoReset` it takes the *true* next
observation from `info["final_obs"]` and cuts bootstrapping only on a true termination, so
time-limit ends still bootstrap from their real last observation.

The buffer is a pytree (`ReplayBuffer`) threaded through the training loop:
`replay_init` → `replay_add` (any batch size up to the capacity, wrapping around) →
`replay_sample` (uniform, with replacement, over the items written so far).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from hrljax.envs.base import State


@struct.dataclass
class Transition:
    """One environment step (or a batch of them: every leaf then has the same leading axes).

    Attributes:
      obs: float32 [..., obs_dim] — observation the action was taken from.
      action: float32 [..., act_dim] (continuous) or int32 [...] (discrete) — the action taken.
      reward: float32 [...] — reward of the step.
      terminal: float32 [...] — 1.0 only for a true termination, `done * (1 - truncation)`;
        targets bootstrap with `(1 - terminal)`, so time-limit ends still bootstrap.
      next_obs: float32 [..., obs_dim] — the true next observation (`info["final_obs"]`), not
        the reset observation that auto-reset puts in `State.obs` after a done step.
    """

    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    terminal: jax.Array
    next_obs: jax.Array


def transition(state: State, action: jax.Array, next_state: State) -> Transition:
    """The `Transition` of one (possibly batched) env step.

    Args:
      state: env State before the step; `obs` float32 [..., obs_dim].
      action: the action passed to `step`; float32 [..., act_dim] or int32 [...].
      next_state: env State returned by `step`; its `reward`, `done` (float32 [...]),
        `info["truncation"]` (float32 [...], from TimeLimit; taken as 0 when absent) and
        `info["final_obs"]` (float32 [..., obs_dim], from AutoReset; `next_state.obs` when
        absent, which is then the true next observation) are used.

    Returns:
      Transition with the leading axes `[...]` of the states.
    """
    done = jnp.asarray(next_state.done, jnp.float32)
    truncation = jnp.asarray(next_state.info.get("truncation", jnp.zeros_like(done)), jnp.float32)
    next_obs = next_state.info.get("final_obs", next_state.obs)
    return Transition(
        obs=jnp.asarray(state.obs, jnp.float32),
        action=jnp.asarray(action),
        reward=jnp.asarray(next_state.reward, jnp.float32),
        terminal=done * (1.0 - truncation),
        next_obs=jnp.asarray(next_obs, jnp.float32),
    )


@struct.dataclass
class ReplayBuffer:
    """A circular buffer of transitions (or of any pytree with the same layout).

    Attributes:
      data: the storage; every leaf has leading axis [capacity] followed by the leaf's
        unbatched shape.
      position: int32 [] — index the next item is written to, in `[0, capacity)`.
      size: int32 [] — number of valid items, `min(items added, capacity)`.
    """

    data: Any
    position: jax.Array
    size: jax.Array

    @property
    def capacity(self) -> int:
        """Number of slots (static: the leading axis of the storage)."""
        return _leading_size(self.data, axis=self.position.ndim)


def _leading_size(tree: Any, axis: int = 0) -> int:
    """The common size of axis `axis` over all leaves of `tree`; raises if they disagree."""
    sizes = {leaf.shape[axis] for leaf in jax.tree.leaves(tree)}
    if len(sizes) != 1:
        raise ValueError(f"every leaf needs the same leading axis, got sizes {sorted(sizes)}")
    return sizes.pop()


def replay_init(example: Transition, capacity: int) -> ReplayBuffer:
    """An empty buffer with zeroed storage shaped after `example`.

    Args:
      example: ONE unbatched transition (or any pytree); only shapes and dtypes are used.
      capacity: number of slots, >= 1 (static).

    Returns:
      ReplayBuffer with `position = size = 0` and every leaf zeros [capacity, *leaf.shape].
    """
    if int(capacity) < 1:
        raise ValueError(f"replay capacity must be >= 1, got {capacity!r}")
    data = jax.tree.map(lambda x: jnp.zeros((int(capacity),) + jnp.shape(x), jnp.asarray(x).dtype), example)
    return ReplayBuffer(data=data, position=jnp.zeros((), jnp.int32), size=jnp.zeros((), jnp.int32))


def replay_add(buffer: ReplayBuffer, batch: Transition) -> ReplayBuffer:
    """Writes a batch at `position`, wrapping around and overwriting the oldest items.

    Args:
      buffer: the buffer.
      batch: transitions with a leading [B] axis on every leaf, `1 <= B <= capacity` (static);
        `batch[i]` goes to slot `(position + i) % capacity`.

    Returns:
      The buffer with `position = (position + B) % capacity` and
      `size = min(size + B, capacity)`.
    """
    capacity = _leading_size(buffer.data)
    count = _leading_size(batch)
    if not 1 <= count <= capacity:
        raise ValueError(f"replay_add needs 1 <= batch size <= capacity {capacity}, got {count}")
    index = (buffer.position + jnp.arange(count, dtype=jnp.int32)) % capacity
    data = jax.tree.map(lambda store, new: store.at[index].set(new.astype(store.dtype)), buffer.data, batch)
    return ReplayBuffer(
        data=data,
        position=((buffer.position + count) % capacity).astype(jnp.int32),
        size=jnp.minimum(buffer.size + count, capacity).astype(jnp.int32),
    )


def replay_sample(buffer: ReplayBuffer, key: jax.Array, batch_size: int) -> Transition:
    """Draws `batch_size` items uniformly, with replacement, from the `size` valid ones.

    Args:
      buffer: the buffer; must hold at least one item (an empty one returns its zeroed slot 0).
      key: PRNG key.
      batch_size: number of items drawn (static).

    Returns:
      Transition (or the stored pytree) with leading axis [batch_size].
    """
    index = jax.random.randint(key, (int(batch_size),), 0, jnp.maximum(buffer.size, 1))
    return jax.tree.map(lambda store: store[index], buffer.data)
