"""The orchard's constants: the tasks, the observation blocks, the normalisers and the layout's
sizes (`hrljax.envs.orchard.orchard`'s docstring says what each block holds), and the sweepable
`OrchardParams`. Shared by the robot base (`base`), its scene and sensing, the task files
(`tasks/`) and `orchard`, which re-exports them."""

from __future__ import annotations

import jax
import numpy as np
from flax import struct

from hrljax.envs.orchard import build_xml as X

TASKS = ("orchard", "arm_reach", "arm_avoid", "base_reach", "base_avoid")
"""The five tasks; the registry name is `orchard` or `orchard_<task>`."""
OBS_BLOCKS = {"arm_reach": (0, 17), "arm_avoid": (17, 39), "base_reach": (39, 45), "base_avoid": (45, 49)}
"""Each worker's slice `[start, stop)` of the 49 state variables (module docstring)."""
OBS_SIZE = 49
"""Length of the full task's observation (the orchard study's state; `observe_humans` adds `HUMAN_OBS`)."""
HUMAN_OBS = 4
"""Variables `observe_humans` appends to the full task's observation (module docstring)."""
ARM_ACTIONS = tuple(range(6))
"""Indices of the arm's joint-velocity commands in the full action."""
BASE_ACTIONS = (6, 7)
"""Indices of the platform's (forward speed, turn rate) in the full action."""
TASK_ACTIONS = {"orchard": ARM_ACTIONS + BASE_ACTIONS, "arm_reach": ARM_ACTIONS, "arm_avoid": ARM_ACTIONS,
                "base_reach": BASE_ACTIONS, "base_avoid": BASE_ACTIONS}
"""Which full-action dimensions each task drives."""

ARM_NORM = 1.2
"""Arm distances are divided by this [m] (about the arm's reach)."""
SENSE_ARM = 1.0
"""Range of the arm's skin [m]: link distances are divided by it and clipped to 1."""
SENSE_OBSTACLES = 3.0
"""Obstacle positions in the arm-avoid block are divided by this [m] and clipped to ±1."""
SENSE_BASE = 2.0
"""Range of the platform's proximity sensing [m]."""
HUMAN_SPEED_NORM = 2.0
"""Relative velocities in the `observe_humans` variables are divided by this [m/s] (platform
plus human at full speed) and clipped to ±1."""
ORCHARD_NORM = 10.0
"""Platform-to-apple distances and differences are divided by this [m] (the orchard's size)."""
ROW_Y = 2.0
"""The tree rows' distance from the lane's centre line [m]."""
TREE_X = (1.5, 4.0, 6.5)
"""Along-row positions of the trunks in each row [m] (before jitter)."""
TREE_JITTER = 0.25
"""Trunk position jitter, uniform ± [m] in x and y."""
CRATE_Y = 1.65
"""Crates stand at y = ±this [m] (beside the rows, with yaw jitter)."""
LANE_Y = 1.2
"""Apples lie within |y| ≤ this [m]; human workers walk within |y| ≤ 1.0."""
LANE_X = (1.0, 8.0)
"""The lane's ends [m]: apples lie in x ∈ [1, `WORK_X_MAX`]; humans turn at these. The
lower end keeps a turning human 0.43 m clear of the platform at its home (x = 0; `BASE_RADIUS + HUMAN_RADIUS` =
0.57 m): with it at 0.5, the humans turned inside the parked platform's footprint and a robot
that never moved was walked into 1.09 times per 600-step episode (32 episodes; 0 at 1.0)."""
START_CLEARANCE = 0.3
"""Least clearance [m] between the platform and any obstacle at a `avoid_start="lane"` reset."""
WORK_X_MAX = 7.5
"""Far end [m] of where the apples lie, x ∈ [`LANE_X[0]`, this] (and where W4's lane start
and the humans' start positions are drawn)."""
PARKED = -50.0
"""x and y [m] of obstacles and apples a task does not use."""
HOME = (0.0, -0.6, 2.0, 0.0, 0.8, 0.0)
"""Arm joint angles at reset [rad] (folded over the platform), before a ±0.1 rad jitter."""
PICK_DISTANCE = X.APPLE_RADIUS + X.EE_RADIUS + 0.02
"""End-effector-to-apple centre distance that picks the apple [m] (touch plus 2 cm)."""
OBSTACLE_Z = np.array([X.TRUNK_HEIGHT / 2] * X.N_TREES + [(X.HUMAN_RADIUS + X.HUMAN_HEIGHT) / 2] * X.N_HUMANS
                      + [X.CRATE_HALF[2]] * X.N_CRATES, np.float32)
"""float32 [obstacles]: height [m] of each obstacle's centre (trunks, humans, crates), for the
arm-avoid block's obstacle centres."""
N_CAPS = X.N_TREES + X.N_HUMANS
"""Vertical capsules (trunks, then humans): the first obstacles."""
N_OBS = N_CAPS + X.N_CRATES
"""Obstacles: the capsules, then the crates."""
CAP_RADIUS = np.array([X.TRUNK_RADIUS] * X.N_TREES + [X.HUMAN_RADIUS] * X.N_HUMANS, np.float32)
"""float32 [caps]: radius [m] of each vertical capsule (trunks, then humans)."""
CAP_Z = np.array([[0.0, X.TRUNK_HEIGHT]] * X.N_TREES + [[X.HUMAN_RADIUS, X.HUMAN_HEIGHT]] * X.N_HUMANS, np.float32)
"""float32 [caps, 2]: bottom and top [m] of each capsule's axis."""
LINK_RADIUS = np.array([r for *_, r, _ in X.LINKS], np.float32)
"""float32 [6]: radius [m] of each arm link's capsule."""


WORKER_ORDER = ("arm_reach", "arm_avoid", "base_reach", "base_avoid")
"""The full task's workers W1–W4 in the order `OrchardEnv.workers` lists them (a
selector's worker index k is `WORKER_ORDER[k]`)."""


@struct.dataclass
class OrchardParams:
    """Sweepable parameters (pytree leaves: changing them does not recompile)."""

    human_speed_min: jax.Array
    """float32 [] — slowest walking speed drawn at reset [m/s]."""
    human_speed_max: jax.Array
    """float32 [] — fastest walking speed drawn at reset [m/s]."""

