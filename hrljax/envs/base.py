"""The environment contract: a frozen `State` pytree and pure `reset` / `step`.

Every hrljax environment — MJX robots and pure-JAX classics alike — is an `Env`:

* `reset(key, params=None) -> State` and `step(state, action) -> State` are pure functions,
  safe under `jit`, `vmap` and `lax.scan`; the env object itself holds only constants
  (the compiled model, ids, the layout).
* Parameters that evaluation sweeps change (scale, start range, …) are an env-specific pytree
  carried in `State.params`: changing their values changes no shapes, so it never recompiles,
  and a sweep can `vmap` over them. `reset` takes them explicitly (default
  `Env.default_params`) and `step` reads them from the state.
* Episode bookkeeping (time limit, auto-reset, batching) lives in `hrljax.envs.wrappers`.

Conventions (as in brax): `done` is 1.0 on the step that ends an episode for any reason; a
time-limit end also sets `info["truncation"] = 1.0` so learners can still bootstrap.
"""

from __future__ import annotations

import abc
import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct


@struct.dataclass
class State:
    """One environment's state; a batch of them has a leading `[B]` axis on every leaf.

    Attributes:
      data: the physics: `mjx.Data` for MJX envs, an env-defined pytree for pure-JAX ones.
      obs: float32 [observation_size] — the observation after this step (after a reset, when
        auto-reset restarted the episode; the true final one is then in `info["final_obs"]`).
      reward: float32 [] — reward of the step that led here (0 after reset).
      done: float32 [] — 1.0 if the episode ended on this step (termination or truncation).
      metrics: dict of float32 [] — per-step quantities worth logging (reward terms, events).
      info: dict — env and wrapper bookkeeping (`"truncation"`, `"steps"`, `"rng"`, …).
      params: the env's sweepable parameters (a pytree of arrays); see the env's docstring.
    """

    data: Any
    obs: jax.Array
    reward: jax.Array
    done: jax.Array
    metrics: dict[str, jax.Array] = struct.field(default_factory=dict)
    info: dict[str, Any] = struct.field(default_factory=dict)
    params: Any = None


@dataclasses.dataclass(frozen=True)
class Bounds:
    """Per-dimension box `[low, high]`; attacks and normalisers scale by `high - low`."""

    low: np.ndarray
    """float32 [n] lower bounds."""
    high: np.ndarray
    """float32 [n] upper bounds."""

    def __post_init__(self):
        low = np.asarray(self.low, np.float32)
        high = np.asarray(self.high, np.float32)
        if low.shape != high.shape or low.ndim != 1:
            raise ValueError(f"Bounds need equal 1-D shapes, got low {low.shape} and high {high.shape}")
        if np.any(high < low):
            raise ValueError(f"Bounds with high < low: low={low}, high={high}")
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)

    @property
    def size(self) -> int:
        """Number of dimensions n."""
        return int(self.low.shape[0])

    @property
    def range(self) -> np.ndarray:
        """float32 [n] `high - low`."""
        return self.high - self.low

    def contains(self, x: jax.Array, atol: float = 1e-5) -> jax.Array:
        """bool [...]: whether every last-axis entry of `x` [..., n] lies inside the box."""
        return jnp.all((x >= self.low - atol) & (x <= self.high + atol), axis=-1)


def to_env_action(env: Env, action: jax.Array) -> jax.Array:
    """Maps a normalised action `[..., act_dim]` in [−1, 1] to the env's declared action box
    (`env.action_bounds`); values outside [−1, 1] are clipped first. Every agent and the Brax
    adapter act through it, so an env's action scaling exists in one place."""
    low, high = env.action_bounds.low, env.action_bounds.high
    return low + (jnp.clip(action, -1.0, 1.0) + 1.0) * 0.5 * (high - low)


@dataclasses.dataclass(frozen=True)
class Hierarchy:
    """What each level of a hierarchy sees of an env, declared by the env (`Env.hierarchy`).

    A goal-setting manager emits relative goals `g` over `goal_dims` of the observation
    (the worker aims for `obs[goal_dims] + g`), each inside `goal_bounds`.
    """

    goal_dims: tuple[int, ...]
    """Observation indices the goals live on (e.g. `(0, 1)`: x, y of a Point env)."""
    goal_bounds: Bounds
    """Range of a goal per goal dimension [observation units]."""
    manager_obs: tuple[int, ...] | None = None
    """Observation indices the manager sees (None: all)."""
    worker_obs: tuple[int, ...] | None = None
    """Observation indices the worker sees, before the goal is appended (None: all)."""

    def __post_init__(self):
        if len(self.goal_dims) != self.goal_bounds.size:
            raise ValueError(f"Hierarchy: {len(self.goal_dims)} goal_dims but goal_bounds of size "
                             f"{self.goal_bounds.size}")

    @property
    def goal_size(self) -> int:
        """Number of goal dimensions."""
        return len(self.goal_dims)


@dataclasses.dataclass(frozen=True)
class WorkerSpec:
    """A pre-trained worker a selecting manager (HDDPG, HPPO) can choose, declared by the env
    (`Env.workers`): which env it is trained on and which part of this env it sees and drives."""

    name: str
    """Label (`selected_<name>` in logs)."""
    env: str
    """Registered name of the env the worker is trained on (`make train ENV=<env>`)."""
    obs_index: tuple[int, ...]
    """Indices of this env's observation that form the worker env's observation, in order."""
    action_index: tuple[int, ...]
    """Indices of this env's action vector that the worker env's action drives, in order."""
    algo: str = "ddpg"
    """Algorithm the worker is trained with."""


class Env(abc.ABC):
    """Abstract environment: constants on the object, everything that changes in `State`."""

    name: str = "env"
    """Registry name, filled in by `hrljax.envs.registry.register`."""

    @property
    @abc.abstractmethod
    def observation_bounds(self) -> Bounds:
        """Declared observation box; observations stay inside it."""

    @property
    @abc.abstractmethod
    def action_bounds(self) -> Bounds:
        """Declared action box for continuous actions (agents output inside it)."""

    @property
    def observation_size(self) -> int:
        """Length of `State.obs`."""
        return self.observation_bounds.size

    @property
    def action_size(self) -> int:
        """Length of the action vector (for discrete envs, the number of choices)."""
        return self.action_bounds.size

    @property
    def discrete_actions(self) -> bool:
        """True when `step` takes an integer action index instead of a vector."""
        return False

    @property
    def episode_length(self) -> int:
        """Default time limit [control steps], applied by `TimeLimit`."""
        return 1000

    def default_params(self) -> Any:
        """The sweepable parameters used when `reset` is given none (a pytree of arrays)."""
        return {}

    @abc.abstractmethod
    def reset(self, key: jax.Array, params: Any = None) -> State:
        """A fresh episode drawn from `key` with `params` (default `default_params`)."""

    @abc.abstractmethod
    def step(self, state: State, action: jax.Array) -> State:
        """Advances one control step; `action` float32 [action_size] (or int32 [] if discrete)."""

    @property
    def hierarchy(self) -> Hierarchy | None:
        """The levels' views and goal space for hierarchical agents (None: not declared)."""
        return None

    @property
    def workers(self) -> tuple[WorkerSpec, ...] | None:
        """The pre-trained workers a selecting manager chooses among (None: not declared)."""
        return None

    @property
    def episode_metrics(self) -> tuple[str, ...]:
        """Keys of `State.metrics` that training logs sum per episode (`episode_<key>` in
        `metrics.jsonl` and TensorBoard; see `EpisodeStats`)."""
        return ()

    @property
    def unwrapped(self) -> Env:
        """The innermost env (wrappers forward to it)."""
        return self

    def carry_over(self, old: State, new: State) -> State:
        """What an auto-reset keeps of the ending episode's state `old` in the fresh one `new`.

        Default: nothing (`new`). An env whose world goes on between episodes (the Panda's
        moving obstacle) overrides it; `AutoReset` calls it.
        """
        return new

    def _params(self, params: Any) -> Any:
        """`params` as arrays, or the defaults when None (shared by every `reset`)."""
        return jax.tree.map(jnp.asarray, self.default_params() if params is None else params)
