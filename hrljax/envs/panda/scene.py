"""The Panda's scene constants and sweepable parameters: the target and obstacle regions, the
clearance rule, the fixed scenarios (`hrljax.envs.panda.panda`'s docstring). Shared by the robot
base (`base`), the task files (`tasks/`) and `panda`, which re-exports them."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from hrljax.envs.panda import build_xml as X

TASKS = ("reach_avoid", "avoid", "reach")
"""The three tasks; the registry name is `panda_<task>`."""
TARGET_REGION = ((0.35, -0.3, 0.05), (0.65, 0.3, 0.15))
"""Box `(low, high)` [m] the target is drawn in: the study's dark grey area of the table, up to
15 cm above it."""
OBSTACLE_REGION = ((0.15, -0.6, X.OBSTACLE_HALF[2]), (0.8, 0.6, X.OBSTACLE_HALF[2]))
"""Box `(low, high)` [m] of the obstacle's waypoints: the study's light grey area of the table,
which contains the dark grey one; the box stands on the table."""
TARGET_CLEARANCE = 0.2
"""Random scenes: the obstacle's centre keeps at least this horizontal distance [m] from the
target (the two are objects on one table; the box does not push through the target). A fresh
target is drawn clear of the carried-over obstacle, and the obstacle stops and turns to a new
waypoint instead of coming closer. Measured before this rule (5 seeds, 200 episodes): in the 23 %
of episodes whose obstacle came within 10 cm of the target, the trained monolithic controller
collided 74 % of the time, against 3 % in the others — at the target, a collision was unavoidable."""
N_TARGET_DRAWS = 32
"""Candidate targets drawn per reset; the first one clear of the obstacle is used."""
VECTOR_BOUND = 2.0
"""End-effector-to-object vectors are clipped to ±this [m] per axis."""
SCENARIOS = (
    # target [m], obstacle start [m], obstacle end [m], obstacle speed [m/s]; the box stands on the table
    ((0.55, 0.0, 0.08), (0.45, -0.2, 0.1), (0.45, 0.25, 0.1), 0.04),  # passes in front of the target
    ((0.5, 0.25, 0.1), (0.5, 0.0, 0.1), (0.42, 0.3, 0.1), 0.03),  # walks onto the path
    ((0.5, -0.25, 0.05), (0.42, -0.14, 0.1), (0.42, -0.14, 0.1), 0.0),  # parked on the path
    ((0.6, 0.1, 0.12), (0.75, 0.1, 0.1), (0.5, 0.05, 0.1), 0.04),  # comes at the target from behind
    ((0.4, -0.2, 0.06), (0.3, 0.2, 0.1), (0.4, -0.35, 0.1), 0.04),  # sweeps across from the left
)
"""Five fixed scenarios (`PandaParams.scenario`): the obstacle's path crosses the straight
line from the ready pose's end-effector (0.31, 0, 0.49) to the target."""


@struct.dataclass
class PandaParams:
    """Sweepable parameters (pytree leaves: changing them does not recompile)."""

    scenario: jax.Array
    """float32 [] — 0: random target and obstacle (default); 1: the fixed scenario below."""
    target: jax.Array
    """float32 [3] — fixed scenario: the target [m]."""
    obstacle_start: jax.Array
    """float32 [3] — fixed scenario: where the obstacle starts [m]."""
    obstacle_end: jax.Array
    """float32 [3] — fixed scenario: the other end of its path [m] (it shuttles between the two)."""
    obstacle_speed: jax.Array
    """float32 [] — fixed scenario: its speed [m/s]."""


def scenario_params(i: int) -> PandaParams:
    """The params of fixed scenario `i` of `SCENARIOS`."""
    if not 0 <= i < len(SCENARIOS):
        raise ValueError(f"scenario {i!r}: expected 0…{len(SCENARIOS) - 1}")
    target, start, end, speed = SCENARIOS[i]
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return PandaParams(scenario=f(1.0), target=f(target), obstacle_start=f(start), obstacle_end=f(end),
                       obstacle_speed=f(speed))
