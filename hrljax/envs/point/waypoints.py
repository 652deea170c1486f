"""A scripted waypoint follower for the Point envs, as pure JAX (jit / scan friendly).

It proves the layouts solvable (the tests drive it along hand-written routes), gives a scripted
baseline, and makes demonstration trajectories. The policy turns towards the current waypoint
and moves only when it faces it, by at most the remaining distance.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from hrljax.envs.base import Env, State
from hrljax.envs.point.point import MAX_TURN

REACHED = 0.1
"""Distance [m] at which a waypoint counts as reached and the next one becomes the target."""
FACING = 0.3
"""Heading error [rad] below which the follower moves forward."""


def waypoint_action(obs: jax.Array, target: jax.Array, start_xy: jax.Array, scale: jax.Array) -> jax.Array:
    """float32 [2] action steering a Point towards `target`.

    Args:
      obs: float32 [4] — `(x − x0, y − y0, θ/2π, t/10)`.
      target: float32 [2] — waypoint `(x, y)` [m], world frame.
      start_xy: float32 [2] — the layout's nominal start `(x0, y0)` [m].
      scale: float32 [] — the env's scale s (a full step is 1/s m).
    """
    delta = target - (start_xy + obs[:2])
    heading = obs[2] * 2 * jnp.pi
    err = jnp.mod(jnp.arctan2(delta[1], delta[0]) - heading + jnp.pi, 2 * jnp.pi) - jnp.pi
    turn = jnp.clip(err / MAX_TURN, -1.0, 1.0)
    facing = jnp.abs(err - turn * MAX_TURN) < FACING
    forward = jnp.where(facing, jnp.clip(jnp.linalg.norm(delta) * scale, 0.0, 1.0), 0.0)
    return jnp.stack([forward, turn])


class RouteStep(NamedTuple):
    """Per-step record of `follow_route` (each field has a leading [steps] axis)."""

    obs: jax.Array
    """float32 [steps, 4] observation after the step."""
    reward: jax.Array
    """float32 [steps] reward of the step."""
    done: jax.Array
    """float32 [steps] episode-end flag."""
    goal: jax.Array
    """float32 [steps] 1.0 on the step that entered the goal."""
    block_travel: jax.Array
    """float32 [steps] block displacement from its start [m]."""


def follow_route(env: Env, state: State, waypoints: jax.Array, steps: int) -> tuple[State, RouteStep]:
    """Drives one (unbatched) Point env through `waypoints` [K, 2] for `steps` steps.

    `env` is a Point env or a wrapper around one; once `done` the follower sends zero actions
    (so with auto-reset the new episode just idles). Returns the last state and the record.
    """
    start_xy = jnp.asarray(env.unwrapped.layout.start[:2], jnp.float32)
    waypoints = jnp.asarray(waypoints, jnp.float32)

    def body(carry, _):
        state, idx, ended = carry
        xy = start_xy + state.obs[:2]
        near = jnp.linalg.norm(waypoints[idx] - xy) < REACHED
        idx = jnp.where(near & (idx < waypoints.shape[0] - 1), idx + 1, idx)
        action = waypoint_action(state.obs, waypoints[idx], start_xy, state.params.scale)
        state = env.step(state, jnp.where(ended, 0.0, action))
        ended = ended | (state.done > 0)
        rec = RouteStep(state.obs, state.reward, state.done, state.metrics["goal"], state.metrics["block_travel"])
        return (state, idx, ended), rec

    (state, _, _), record = jax.lax.scan(body, (state, jnp.int32(0), jnp.bool_(False)), None, length=steps)
    return state, record
