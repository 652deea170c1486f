"""`probe_goal`: a probe where only a worker that follows its manager's goals can score.

A point in the plane starts at the origin; a target is drawn uniformly in
`[−target_range, target_range]²` at reset. Observation float32 [4]: `(x, y, tx, ty)`.
Action float32 [2] ∈ [−1, 1]²: the point moves by `step_size · a` (clipped to the arena
`[−1, 1]²`). Reward every step: `−‖p' − t‖₂` (dense, 0 at the target). Episodes are cut by
the time limit only (`episode_length` steps, truncation).

Its `Hierarchy` lets the manager see everything but the WORKER see
only `(x, y)` and its goal: the worker cannot know where the target is, so the hierarchy
scores only if the manager learns to set goals towards the target (`g ≈ t − p`) and the worker
learns to follow them. A random goal-setter gives a return near that of random motion.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from hrljax.envs.base import Bounds, Env, Hierarchy, State


@dataclasses.dataclass(frozen=True)
class GoalProbeConfig:
    """Construction-time settings of `probe_goal`."""

    episode_length: int = 30
    """Time limit [steps]."""
    step_size: float = 0.2
    """Largest move per step per axis [units] (action ±1)."""
    target_range: float = 0.8
    """Targets are uniform in `[−target_range, target_range]²` [units]."""

    def __post_init__(self):
        if self.episode_length < 1:
            raise ValueError(f"episode_length must be >= 1, got {self.episode_length!r}")
        if not self.step_size > 0:
            raise ValueError(f"step_size must be > 0, got {self.step_size!r}")
        if not 0 < self.target_range <= 1:
            raise ValueError(f"target_range must be in (0, 1], got {self.target_range!r}")


@struct.dataclass
class GoalProbeParams:
    """Sweepable parameters."""

    step_size: jax.Array
    """float32 [] — largest move per step per axis."""


class GoalProbe(Env):
    """See the module docstring."""

    def __init__(self, config: GoalProbeConfig = GoalProbeConfig()):
        self.config = config

    @property
    def observation_bounds(self) -> Bounds:
        """Position and target, each in the arena `[−1, 1]`."""
        return Bounds(low=[-1.0] * 4, high=[1.0] * 4)

    @property
    def action_bounds(self) -> Bounds:
        """`a ∈ [−1, 1]²`."""
        return Bounds(low=[-1.0, -1.0], high=[1.0, 1.0])

    @property
    def episode_length(self) -> int:
        """Time limit [steps]."""
        return self.config.episode_length

    @property
    def hierarchy(self) -> Hierarchy:
        """Goals on (x, y) within ±2 (any offset across the arena); the worker sees only (x, y)."""
        return Hierarchy(goal_dims=(0, 1), goal_bounds=Bounds(low=[-2.0, -2.0], high=[2.0, 2.0]),
                         manager_obs=None, worker_obs=(0, 1))

    def default_params(self) -> GoalProbeParams:
        """Step size from the config."""
        return GoalProbeParams(step_size=jnp.float32(self.config.step_size))

    def reset(self, key: jax.Array, params: GoalProbeParams | None = None) -> State:
        """Point at the origin, a fresh target."""
        r = self.config.target_range
        target = jax.random.uniform(key, (2,), minval=-r, maxval=r)
        obs = jnp.concatenate([jnp.zeros(2), target]).astype(jnp.float32)
        zero = jnp.zeros((), jnp.float32)
        return State(data=obs, obs=obs, reward=zero, done=zero, metrics={"distance": jnp.linalg.norm(target)},
                     info={}, params=self._params(params))

    def step(self, state: State, action: jax.Array) -> State:
        """Move, then reward `−distance`."""
        a = jnp.clip(jnp.asarray(action, jnp.float32), -1.0, 1.0)
        pos = jnp.clip(state.obs[:2] + state.params.step_size * a, -1.0, 1.0)
        obs = jnp.concatenate([pos, state.obs[2:]])
        dist = jnp.linalg.norm(pos - state.obs[2:])
        return state.replace(data=obs, obs=obs, reward=-dist, done=jnp.zeros((), jnp.float32),
                             metrics={"distance": dist})
