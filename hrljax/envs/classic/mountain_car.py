"""MountainCar-v0 and MountainCarContinuous-v0 in pure JAX (docs/studies/mountain_car.md, the navigation study).

Gym's published dynamics, one control step with push `u ∈ [−1, 1]` (discrete: `u = a − 1`
for `a ∈ {0, 1, 2}`; continuous: `u = clip(a₀, −1, 1)`), in this order:

1. `v ← clip(v + u·force − gravity·cos(3p), −0.07, 0.07)`;
2. `p ← clip(p + v, −1.2, 0.6)`;
3. the left wall is inelastic: if `p = −1.2` and `v < 0` then `v ← 0`;
4. the goal is reached (termination, `done = 1`) when `p ≥ goal` and `v ≥ 0` (goal 0.5
   discrete, 0.45 continuous; goal velocity 0).

Reward: discrete −1 every step; continuous `100·goal − 0.1·u²`. Start `p ~ U(−0.6, −0.4)`,
`v = 0`. Observation float32 [2] `(p, v)` (position in Gym's unitless metres, velocity per
step). The time limits (200 / 999 steps) are the `episode_length` the
`TimeLimit` wrapper applies; the env itself never truncates.

`force` and `gravity` are sweepable (`MountainCarParams`, float32 [] leaves), so a
dynamics sweep neither retraces nor recompiles.
"""

from __future__ import annotations

import abc
import dataclasses
import math

import jax
import jax.numpy as jnp
from flax import struct

from hrljax.envs.base import Bounds, Env, State

MIN_POSITION = -1.2
"""Left wall [position units]."""
MAX_POSITION = 0.6
"""Right end of the track [position units]."""
MAX_SPEED = 0.07
"""Velocity clip [position units per step]."""
START_LOW, START_HIGH = -0.6, -0.4
"""Start position range `U(START_LOW, START_HIGH)`."""
GOAL_VELOCITY = 0.0
"""The goal also needs `v >= GOAL_VELOCITY` (Gym's default 0)."""


def discrete_index(action: jax.Array, n: int) -> jax.Array:
    """int32 [] — the choice in `{0, …, n−1}` that `action` selects.

    Accepts an index, int or float [] or [1] (floats rounded; clipped to the valid range), or
    float [n] scores (one-hot or logits; the argmax is taken), so generic code that feeds every
    env a float vector of `action_size` entries still drives a discrete env.
    """
    action = jnp.asarray(action)
    if action.shape in ((), (1,)):
        index = jnp.reshape(action, ())
        if not jnp.issubdtype(index.dtype, jnp.integer):
            index = jnp.round(index)
        return jnp.clip(index.astype(jnp.int32), 0, n - 1)
    if action.shape == (n,):
        return jnp.argmax(action).astype(jnp.int32)
    raise ValueError(
        f"discrete action must be an index of shape () or (1,) or scores of shape ({n},), "
        f"got shape {action.shape}"
    )


@dataclasses.dataclass(frozen=True)
class MountainCarConfig:
    """Construction-time settings (`hrljax.make("mountain_car", force=0.002, ...)`).

    The defaults are MountainCar-v0's; `mountain_car_continuous` registers
    `CONTINUOUS_CONFIG` (999 steps, force 0.0015) as its default instead.
    """

    episode_length: int = 200
    """Time limit [steps] applied by the time-limit wrapper (docs/studies/mountain_car.md: 200 discrete, 999 continuous)."""
    force: float = 0.001
    """Default action gain [velocity per step per unit push] (docs/studies/mountain_car.md: 0.001 discrete, 0.0015 continuous)."""
    gravity: float = 0.0025
    """Default gravity term [velocity per step]; the slope adds `−gravity·cos(3p)` (docs/studies/mountain_car.md: 0.0025)."""

    def __post_init__(self):
        if self.episode_length < 1:
            raise ValueError(f"episode_length must be >= 1, got {self.episode_length!r}")
        if not (math.isfinite(self.force) and self.force > 0):
            raise ValueError(f"force must be finite and > 0, got {self.force!r}")
        if not (math.isfinite(self.gravity) and self.gravity >= 0):
            raise ValueError(f"gravity must be finite and >= 0, got {self.gravity!r}")


CONTINUOUS_CONFIG = MountainCarConfig(episode_length=999, force=0.0015)
"""MountainCarContinuous-v0's defaults (docs/studies/mountain_car.md)."""


@struct.dataclass
class MountainCarParams:
    """Sweepable parameters (pytree leaves: changing them does not recompile)."""

    force: jax.Array
    """float32 [] — action gain [velocity per step per unit push]."""
    gravity: jax.Array
    """float32 [] — gravity term [velocity per step]."""


@struct.dataclass
class MountainCarData:
    """The car's physical state (`State.data`)."""

    position: jax.Array
    """float32 [] — position p ∈ [−1.2, 0.6]."""
    velocity: jax.Array
    """float32 [] — velocity v ∈ [−0.07, 0.07] [position units per step]."""


def physics_step(data: MountainCarData, push: jax.Array, params: MountainCarParams) -> MountainCarData:
    """Gym's update for push `u` float32 [] ∈ [−1, 1]: velocity, clip, position, clip, left wall."""
    v = data.velocity + push * params.force - params.gravity * jnp.cos(3.0 * data.position)
    v = jnp.clip(v, -MAX_SPEED, MAX_SPEED)
    p = jnp.clip(data.position + v, MIN_POSITION, MAX_POSITION)
    v = jnp.where((p <= MIN_POSITION) & (v < 0), 0.0, v)
    return MountainCarData(position=p.astype(jnp.float32), velocity=v.astype(jnp.float32))


class _MountainCar(Env):
    """Shared reset, step and spaces; subclasses define the push, the goal and the reward."""

    goal_position: float
    """Position at or beyond which (with `v >= 0`) the episode terminates."""

    def __init__(self, config: MountainCarConfig):
        self.config = config

    @property
    def observation_bounds(self) -> Bounds:
        """`(p, v) ∈ [−1.2, 0.6] × [−0.07, 0.07]`."""
        return Bounds(low=[MIN_POSITION, -MAX_SPEED], high=[MAX_POSITION, MAX_SPEED])

    @property
    def episode_length(self) -> int:
        """Time limit [steps] (docs/studies/mountain_car.md: 200 discrete, 999 continuous)."""
        return self.config.episode_length

    def default_params(self) -> MountainCarParams:
        """Force and gravity from the config."""
        return MountainCarParams(
            force=jnp.float32(self.config.force), gravity=jnp.float32(self.config.gravity)
        )

    @abc.abstractmethod
    def _push(self, action: jax.Array) -> jax.Array:
        """float32 [] push `u ∈ [−1, 1]` for `action`."""

    @abc.abstractmethod
    def _reward(self, push: jax.Array, goal: jax.Array) -> jax.Array:
        """float32 [] reward of a step with push `u` that reached the goal iff `goal` = 1."""

    def reset(self, key: jax.Array, params: MountainCarParams | None = None) -> State:
        """`p ~ U(−0.6, −0.4)`, `v = 0`; reward, done and `metrics["goal"]` 0."""
        params = self._params(params)
        position = jax.random.uniform(key, (), jnp.float32, START_LOW, START_HIGH)
        data = MountainCarData(position=position, velocity=jnp.zeros((), jnp.float32))
        zero = jnp.zeros((), jnp.float32)
        return State(
            data=data, obs=self._obs(data), reward=zero, done=zero,
            metrics={"goal": zero}, info={}, params=params,
        )

    def step(self, state: State, action: jax.Array) -> State:
        """One Gym step (module docstring); `done = metrics["goal"] = 1` on reaching the goal."""
        push = self._push(action)
        data = physics_step(state.data, push, state.params)
        goal = ((data.position >= self.goal_position) & (data.velocity >= GOAL_VELOCITY)).astype(jnp.float32)
        return state.replace(
            data=data, obs=self._obs(data), reward=self._reward(push, goal), done=goal,
            metrics={"goal": goal},
        )

    @staticmethod
    def _obs(data: MountainCarData) -> jax.Array:
        """float32 [2] `(p, v)`."""
        return jnp.stack([data.position, data.velocity]).astype(jnp.float32)


class MountainCarEnv(_MountainCar):
    """MountainCar-v0: 3 actions (0 push left, 1 no push, 2 push right), reward −1 per step.

    `step` takes an int32 [] action index (see `discrete_index` for the other accepted
    forms). `action_size` is the number of choices, 3; `action_bounds` is the index range
    `[0, 2]` (one dimension).
    """

    goal_position = 0.5

    def __init__(self, config: MountainCarConfig = MountainCarConfig()):
        super().__init__(config)

    @property
    def action_bounds(self) -> Bounds:
        """The index range `[0, 2]` (a single dimension; `action_size` is the 3 choices)."""
        return Bounds(low=[0.0], high=[2.0])

    @property
    def action_size(self) -> int:
        """Number of choices, 3."""
        return 3

    @property
    def discrete_actions(self) -> bool:
        """True: `step` takes an action index."""
        return True

    def _push(self, action: jax.Array) -> jax.Array:
        return (discrete_index(action, 3) - 1).astype(jnp.float32)

    def _reward(self, push: jax.Array, goal: jax.Array) -> jax.Array:
        return jnp.float32(-1.0)


class MountainCarContinuousEnv(_MountainCar):
    """MountainCarContinuous-v0: action float32 [1] ∈ [−1, 1] (clipped); reward `100·goal − 0.1·a²`.

    The action cost uses the clipped action, so out-of-box actions cost no more than ±1.
    """

    goal_position = 0.45

    def __init__(self, config: MountainCarConfig = CONTINUOUS_CONFIG):
        super().__init__(config)

    @property
    def action_bounds(self) -> Bounds:
        """`a ∈ [−1, 1]`: push as a fraction of `force`."""
        return Bounds(low=[-1.0], high=[1.0])

    def _push(self, action: jax.Array) -> jax.Array:
        return jnp.clip(jnp.reshape(jnp.asarray(action, jnp.float32), (-1,))[0], -1.0, 1.0)

    def _reward(self, push: jax.Array, goal: jax.Array) -> jax.Array:
        return (100.0 * goal - 0.1 * push**2).astype(jnp.float32)
