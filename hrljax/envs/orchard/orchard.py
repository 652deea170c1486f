"""The orchard (the orchard study, docs/studies/orchard.md): a 6-DOF arm on a mobile platform picks up
fallen apples among trees, walking human workers and crates. Simulated by MJX.

One class, five tasks (the registry names `orchard` and `orchard_<task>`):

* `orchard` — the full harvesting task: drive to the target apple, touch it with the
  end-effector (it is picked and the next one becomes the target) until all
  `N_APPLES` are picked or time runs out. Observation: all 49 state variables (53 with `observe_humans`);
  action: all 8 (arm then base).
* `arm_reach` (worker W1), `arm_avoid` (W2), `base_reach` (W3), `base_avoid` (W4) — the
  workers' training environments: each sees only its block of the state and drives only its
  part of the robot (the other part is held still), with its own reward and layout.

**Action** (`orchard`: float32 [8]; arm tasks the first 6, base tasks the last 2), each in
[−1, 1]: joint velocities `a_i · arm_speed` [rad/s] of j1…j6, then the platform's forward speed
`a_6 · base_speed` [m/s] and turn rate `a_7 · base_turn` [rad/s]. The platform drives like a
differential-drive base: its x/y velocity servos get `v (cos ψ, sin ψ)`, with heading ψ at the
start of the control step. An idle arm (all six arm components 0: a base worker acting under
HDDPG/HPPO, or a base worker's own env) is stowed at `HOME` (`OrchardConfig.idle_arm`).

**The state variables** (docs/studies/orchard.md lists 48 but its items add up to 49; these are the 49,
`OBS_BLOCKS` gives each worker's slice; "norm." means divided by the constant named and
clipped to the declared bounds):

* arm reach [0:17] — 12: 3-D positions of the origins of joints 3–6 in the platform frame,
  relative to the arm mount, norm. by `ARM_NORM` (the seed's "joints 2–6": joint 2's origin
  never moves in that frame, so the four moving origins are the 12 numbers); 1: end-effector to
  apple distance, norm. `ARM_NORM`; 4: the apple minus the end-effector in the platform
  frame (3, norm. `ARM_NORM`) and the apple's bearing from the arm's j1 direction (1, /π).
* arm avoid [17:39] — 6: each link's distance to its nearest obstacle, norm. `SENSE_ARM`;
  1: any link touching; 6: per-link touching flags; 9: centres of the three obstacles nearest
  the platform, relative to the arm mount in the platform frame, norm. `SENSE_OBSTACLES`.
* base reach [39:45] — 1: the platform is within `base_reach` of the apple ("goal touched");
  1: platform-to-apple distance norm. `ORCHARD_NORM`; 4: the apple minus the platform,
  twice (the seed's word): in the world frame and in the platform frame, norm. `ORCHARD_NORM`.
* base avoid [45:49] — 1: platform distance to its nearest obstacle, norm. `SENSE_BASE`;
  1: touching flag; 2: that obstacle's centre minus the platform in the platform frame, norm.
  `SENSE_BASE`.
* only with `OrchardConfig.observe_humans` (not the orchard study's state; off by default), the full
  task's observation gains [49:53] — the walking human nearest to the platform: its position
  minus the platform's (2, platform frame, norm. `SENSE_BASE`) and its velocity minus the
  platform's (2, platform frame, norm. `HUMAN_SPEED_NORM`). The full task's workers' blocks
  stay as above; W4's own env (`base_avoid`) with `observe_humans` sees [45:53], its block and
  these 4 (`python -m experiments.orchard_avoid_worker`).

**Rewards** (docs/studies/orchard.md, distances normalised as in the observation):

* `arm_reach`: `−d_ee + 1` on touching the apple (ends the episode);
* `arm_avoid`: `Σ_links d_link − 1` if any link touches;
* `base_reach`: `−d_base + 1` on arrival within `base_reach` (ends the episode);
* `base_avoid`: `d_nearest − 1` if the platform touches;
* `orchard` (the task reward of the managers and the flat baselines, the seed's "combined
  reward"): +`apple_bonus` (10) per apple picked, +1 the first time the platform arrives near each target apple
  (once per apple: a first pipeline run's flat DDPG learned to drive in and out for it),
  −`touch_penalty` (1) per step in which anything touches, the reach terms as progress `Φ(s′) − Φ(s)` with
  `Φ = −(d_ee + d_base)` measured to the same apple on both sides, and `avoid_weight` ×
  the avoid terms shifted to be ≤ 0 (`mean_links d_link − 1 + d_nearest − 1`). Progress instead
  of raw `−d` because a raw distance would punish every pick (the next apple is farther); it is
  potential-based shaping (Ng, Harada & Russell 1999), which keeps the optimal policy.
  Why 10 per apple and `avoid_weight` 0.02 (`python -m experiments.orchard_rewards` →
  `benchmarks/orchard_rewards.json`: fixed policies over the trained workers). Under +1 and
  0.1, harvesting scored −17 to −36 (4.4–4.9 apples, 18–20 touching steps, mostly walking humans
  bumping into the robot as it works the lane) against −14.5 for standing still, and the
  managers trained on it found −9 by harvesting nothing (HDDPG: 0.08 apples per episode).
  Under 10 and 0.02 the same harvesting scores 30 to 38 and standing still −2.9, and the
  managers harvest.

**Contact** ("touching"): signed distance ≤ `touch_margin`. The platform is stopped physically
by MuJoCo contacts (it cannot pass through a trunk); the arm is sensed exactly by geometry
(`.geometry`) and penalised, and meets the floor physically (`.build_xml`).

**Layout**, drawn from the reset key: two rows of trunks at y = ±`ROW_Y` with jitter;
crates beside the rows; human workers walking along the lane (x) at speeds drawn from
`params.human_speed_{min,max}` [m/s], turning at the lane's ends, blind to the robot unless
`OrchardConfig.humans_yield` (then they stop short of it); apples on the lane's ground, picked
in order of x. Obstacles a task does not use are parked far away.

**Metrics** per step: `picked` (apple picked this step), `apples` (picked so far),
`touching` (any contact), `collision` (a contact that was not there the step before),
`human_collision` (a collision in which a walking human is touched: they walk into the robot),
`base_travel` [m] and `arm_path` [m] (end-effector displacement).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct

from hrljax.envs import geometry as G
from hrljax.envs.base import Bounds, State, WorkerSpec
from hrljax.envs.mjx_env import MjxEnv, kinematics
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
_OBSTACLE_Z = np.array([X.TRUNK_HEIGHT / 2] * X.N_TREES + [(X.HUMAN_RADIUS + X.HUMAN_HEIGHT) / 2] * X.N_HUMANS
                       + [X.CRATE_HALF[2]] * X.N_CRATES, np.float32)
_N_CAPS = X.N_TREES + X.N_HUMANS
_N_OBS = _N_CAPS + X.N_CRATES


@dataclasses.dataclass(frozen=True)
class OrchardConfig:
    """Construction-time settings (`hrljax.make("orchard", base_speed=0.5)`)."""

    episode_length: int = 600
    """Time limit [control steps] (dt = 0.1 s): 600 for the full task, 100 for the arm workers
    and 200 for the base workers (their registered defaults)."""
    n_frames: int = 5
    """Physics substeps per control step (timestep 0.02 s)."""
    arm_speed: float = 1.5
    """Joint speed at |action| = 1 [rad/s]."""
    base_speed: float = 1.0
    """Platform forward speed at |action| = 1 [m/s]."""
    base_turn: float = 1.5
    """Platform turn rate at |action| = 1 [rad/s]."""
    base_reach: float = 0.8
    """The platform has "reached" the apple within this horizontal distance [m] (the arm then
    reaches it)."""
    touch_margin: float = 0.01
    """Signed distance [m] at or below which a link or the platform counts as touching."""
    avoid_weight: float = 0.02
    """Weight of the (non-positive) avoidance terms in the full task's reward."""
    touch_penalty: float = 1.0
    """What the full task's reward loses per step in which anything touches (the workers' own
    rewards keep the orchard study's −1; docs/studies/orchard.md measures 3)."""
    observe_humans: bool = False
    """Append the nearest walking human's position and velocity relative to the platform to the
    full task's observation (`HUMAN_OBS` variables, module docstring). Not the orchard study's state;
    the workers' observations do not change (measured in docs/studies/orchard.md)."""
    apple_bonus: float = 10.0
    """Reward of the full task for each apple picked (the orchard study's worker reward is +1; the
    module docstring says why the full task pays 10)."""
    humans_yield: bool = False
    """Human workers stop for the robot: a human stays put for a step when walking on would bring
    them within `human_yield_gap` of the platform or the arm (as the robot stood at the start of
    the step) and closer than they are. Off (the default, and every table), the humans keep to
    their paths blind and walk into a robot in their way: the human's step closed the last gap in
    47–67 % of each agent's human collisions (docs/studies/orchard.md). The orchard study says
    nothing of how the humans move; yielding humans did not lower the trained agents' collisions
    enough to change the default."""
    human_yield_gap: float = 0.2
    """Clearance [m] below which a yielding human does not step closer (`humans_yield`): 2.5
    steps of the fastest walk, so a human walking at the robot stops short of it."""
    human_speed_min: float = 0.2
    """Slowest walking speed of a human worker [m/s] (default of `params`)."""
    human_speed_max: float = 0.8
    """Fastest walking speed of a human worker [m/s] (default of `params`)."""
    idle_arm: str = "stow"
    """What the arm does when an action leaves it idle (all six arm components exactly 0, as
    HDDPG/HPPO's selection does whenever a base worker acts, and as the base workers' own envs
    do): `"stow"` servoes it to `HOME` (folded over the platform) at `stow_gain`;
    `"hold"` keeps it still (zero joint velocity). "stow" halves the collisions of a trained
    HDDPG: an arm frozen in its last reaching pose sweeps into the walking humans as the platform
    drives (docs/studies/orchard.md)."""
    stow_gain: float = 2.0
    """Joint speed per radian from `HOME` while stowing [1/s], capped at `arm_speed`."""
    obs_lags: tuple[int, ...] = ()
    """Steps [control steps] back at which the observation is repeated after the current one
    (`ObservationHistory`; `(5,)`: the 49 variables now and 0.5 s
    ago), so a manager can tell from the orchard study's own variables where an obstacle is moving. The
    current observation comes first, so the workers' blocks keep their indices. Empty: no
    history (the study's state). Measured in docs/studies/orchard.md."""
    avoid_start: str = "end"
    """Where W4's training env (`base_avoid`) puts the platform at reset: `"end"`, x ∈ [0, 1] m
    at the lane's lower end (as `base_reach`), which the walking humans never pass; `"lane"`,
    x ∈ [1, 7.5] m and |y| ≤ 1 m, where the humans walk and the full task's robot works, at least
    `START_CLEARANCE` from every trunk, crate and human (the first of 16 draws that is).
    The default-trained W4 already evades in the lane, so the default stays `"end"`
    (docs/studies/orchard.md)."""

    def __post_init__(self):
        object.__setattr__(self, "obs_lags", tuple(self.obs_lags))
        if any(int(lag) < 1 for lag in self.obs_lags):
            raise ValueError(f"obs_lags must be steps >= 1, got {self.obs_lags!r}")
        for name in ("episode_length", "n_frames"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}={getattr(self, name)!r}: expected an integer >= 1")
        if self.idle_arm not in ("stow", "hold"):
            raise ValueError(f"idle_arm={self.idle_arm!r}: expected 'stow' or 'hold'")
        if self.avoid_start not in ("end", "lane"):
            raise ValueError(f"avoid_start={self.avoid_start!r}: expected 'end' or 'lane'")
        for name in ("arm_speed", "base_speed", "base_turn", "base_reach", "stow_gain"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}={getattr(self, name)!r}: expected > 0")
        for name in ("touch_margin", "avoid_weight", "apple_bonus", "human_speed_min", "touch_penalty",
                     "human_yield_gap"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name}={getattr(self, name)!r}: expected >= 0")
        if self.human_speed_max < self.human_speed_min:
            raise ValueError(f"human_speed_max={self.human_speed_max!r} is below human_speed_min="
                             f"{self.human_speed_min!r}")


@struct.dataclass
class OrchardParams:
    """Sweepable parameters (pytree leaves: changing them does not recompile)."""

    human_speed_min: jax.Array
    """float32 [] — slowest walking speed drawn at reset [m/s]."""
    human_speed_max: jax.Array
    """float32 [] — fastest walking speed drawn at reset [m/s]."""


WORKER_ORDER = ("arm_reach", "arm_avoid", "base_reach", "base_avoid")
"""The full task's workers W1–W4 in the order `OrchardEnv.workers` lists them (a
selector's worker index k is `WORKER_ORDER[k]`)."""


def harvest_rule(obs: jax.Array, base_clearance: float = 0.3, arm_clearance: float = 0.1) -> jax.Array:
    """A hand-written selector over the four workers, the reference a learned manager is
    measured against (`rule` in `benchmarks/orchard.md`): which worker the obvious
    strategy runs, from the full task's observation alone.

    Args:
      obs: float32 [..., 49], the `orchard` observation (module docstring).
      base_clearance: while the platform has not arrived, `base_avoid` drives when the
        nearest obstacle is closer than this to the platform [m].
      arm_clearance: `arm_avoid` moves the arm when a link is closer than this to an
        obstacle [m] (while the platform drives, the base rule wins over it).

    Returns:
      int32 [...], an index into `WORKER_ORDER`: `base_reach` until the platform has
      arrived, then `arm_reach`, overridden by the avoid workers as above. For
      `hrljax.agents.hrl.select.rule_manager`.
    """
    arrived = obs[..., OBS_BLOCKS["base_reach"][0]] > 0.5
    a0 = OBS_BLOCKS["arm_avoid"][0]
    d_link = jnp.min(obs[..., a0:a0 + 6], axis=-1) * SENSE_ARM
    d_base = obs[..., OBS_BLOCKS["base_avoid"][0]] * SENSE_BASE
    k = WORKER_ORDER.index
    choice = jnp.where(arrived, k("arm_reach"), k("base_reach"))
    choice = jnp.where(d_link < arm_clearance, k("arm_avoid"), choice)
    choice = jnp.where((d_base < base_clearance) & ~arrived, k("base_avoid"), choice)
    return choice.astype(jnp.int32)


def nearest_human(obs: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """The `observe_humans` variables of the full task's observation, decoded.

    Args:
      obs: float32 [..., 53], the `orchard` observation with `observe_humans`.

    Returns:
      `(rel, vel, gap, closing)`: the nearest walking human's position minus the platform's
      [m] and its velocity minus the platform's [m/s], both float32 [..., 2] in the platform frame
      (clipped as observed: ±`SENSE_BASE` and ±`HUMAN_SPEED_NORM` per axis); the
      clearance between the two bodies' circles [m], float32 [...]; and whether that gap is
      shrinking, bool [...].
    """
    rel = obs[..., OBS_SIZE:OBS_SIZE + 2] * SENSE_BASE
    vel = obs[..., OBS_SIZE + 2:OBS_SIZE + HUMAN_OBS] * HUMAN_SPEED_NORM
    gap = jnp.linalg.norm(rel, axis=-1) - X.BASE_RADIUS - X.HUMAN_RADIUS
    return rel, vel, gap, jnp.sum(rel * vel, axis=-1) < 0.0


def _rot(yaw: jax.Array, v: jax.Array) -> jax.Array:
    """The 2-D vectors `v` [..., 2] rotated by `−yaw` (world → platform frame)."""
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    return jnp.stack([c * v[..., 0] + s * v[..., 1], -s * v[..., 0] + c * v[..., 1]], -1)


class OrchardEnv(MjxEnv):
    """One of the five orchard tasks; see the module docstring."""

    unroll_substeps = False
    """Substeps as a rolled loop: measured on 2 cores, unrolling made the batched step 10 % faster
    but doubled its compile time (55 s → 30 s rolled), which every test and run pays."""

    def __init__(self, task: str = "orchard", config: OrchardConfig = OrchardConfig()):
        if task not in TASKS:
            raise ValueError(f"task={task!r}: expected one of {', '.join(TASKS)}")
        super().__init__(X.XML_PATH, config.n_frames)
        self.task, self.config = task, config
        m = self.mj_model

        def jid(name):
            return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)

        def bid(name):
            return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)

        def mocap(prefix, n):
            return np.array([m.body_mocapid[bid(f"{prefix}{i}")] for i in range(n)], np.int32)

        for name, n in (("tree", X.N_TREES), ("human", X.N_HUMANS), ("crate", X.N_CRATES), ("apple", X.N_APPLES)):
            if any(bid(f"{name}{i}") < 0 for i in range(n)):
                raise ValueError(f"{self.xml_path}: expected bodies {name}0…{name}{n - 1}; run `make xml`")
        self._q_base = np.array([m.jnt_qposadr[jid(j)] for j in ("base_x", "base_y", "base_yaw")], np.int32)
        self._dof_base = np.array([m.jnt_dofadr[jid(j)] for j in ("base_x", "base_y")], np.int32)
        self._q_arm = np.array([m.jnt_qposadr[jid(j)] for j, *_ in X.LINKS], np.int32)
        self._links = np.array([bid(f"link{i + 1}") for i in range(len(X.LINKS))], np.int32)
        self._link_radius = np.array([r for *_, r, _ in X.LINKS], np.float32)
        self._ee = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ee")
        self._m_tree, self._m_human = mocap("tree", X.N_TREES), mocap("human", X.N_HUMANS)
        self._m_crate, self._m_apple = mocap("crate", X.N_CRATES), mocap("apple", X.N_APPLES)
        self._cap_radius = np.array([X.TRUNK_RADIUS] * X.N_TREES + [X.HUMAN_RADIUS] * X.N_HUMANS, np.float32)
        self._cap_z = np.array([[0.0, X.TRUNK_HEIGHT]] * X.N_TREES + [[X.HUMAN_RADIUS, X.HUMAN_HEIGHT]] * X.N_HUMANS,
                               np.float32)
        self._actions = np.array(TASK_ACTIONS[task], np.int32)
        self._arm_limit = np.array([rng for *_, rng in X.LINKS], np.float32)

    # -- declared spaces ---------------------------------------------------------------------

    def full_observation_bounds(self) -> Bounds:
        """Bounds of the full task's observation: the 49 state variables (and the
        `observe_humans` ones; module docstring)."""
        lo, hi = [], []

        def add(n, low, high):
            lo.extend([low] * n)
            hi.extend([high] * n)

        add(12, -1.5, 1.5)  # joint origins / ARM_NORM: |p| ≤ 1.1 m reach + mount offset
        add(1, 0.0, 2.0)
        add(3, -2.0, 2.0)
        add(1, -1.0, 1.0)
        add(6, 0.0, 1.0)
        add(7, 0.0, 1.0)
        add(9, -1.0, 1.0)
        add(1, 0.0, 1.0)
        add(1, 0.0, 1.0)
        add(4, -1.0, 1.0)
        add(1, 0.0, 1.0)
        add(1, 0.0, 1.0)
        add(2, -1.0, 1.0)
        if self.config.observe_humans:
            add(HUMAN_OBS, -1.0, 1.0)
        return Bounds(low=lo, high=hi)

    @property
    def observation_bounds(self) -> Bounds:
        """The full observation for `orchard`, the worker's block (`OBS_BLOCKS`) otherwise."""
        full = self.full_observation_bounds()
        if self.task == "orchard":
            return full
        a, b = self._block
        return Bounds(low=full.low[a:b], high=full.high[a:b])

    @property
    def _block(self) -> tuple[int, int]:
        """`[start, stop)` of this worker task's observation in the full one: its
        `OBS_BLOCKS` entry, and for `base_avoid` with `observe_humans` the
        `HUMAN_OBS` variables after it (`[45:53]`)."""
        a, b = OBS_BLOCKS[self.task]
        if self.task == "base_avoid" and self.config.observe_humans:
            b = OBS_SIZE + HUMAN_OBS
        return a, b

    @property
    def action_bounds(self) -> Bounds:
        """[−1, 1] per driven dimension (module docstring)."""
        n = len(TASK_ACTIONS[self.task])
        return Bounds(low=[-1.0] * n, high=[1.0] * n)

    @property
    def episode_length(self) -> int:
        """Time limit [control steps]."""
        return self.config.episode_length

    @property
    def workers(self) -> tuple[WorkerSpec, ...] | None:
        """The full task's four workers W1–W4 (the orchard study), each trained with DDPG on
        `orchard_<task>`; None for the worker envs themselves."""
        if self.task != "orchard":
            return None
        return tuple(WorkerSpec(task, f"orchard_{task}", tuple(range(*OBS_BLOCKS[task])), TASK_ACTIONS[task])
                     for task in WORKER_ORDER)

    def default_params(self) -> OrchardParams:
        """Human walking speeds from the config."""
        return OrchardParams(human_speed_min=jnp.float32(self.config.human_speed_min),
                             human_speed_max=jnp.float32(self.config.human_speed_max))

    # -- layout ------------------------------------------------------------------------------

    def _layout(self, key: jax.Array, params: OrchardParams):
        """Obstacles, apples, humans and the platform's start for this task (module docstring)."""
        ks = jax.random.split(key, 12)
        u = lambda k, shape, lo, hi: jax.random.uniform(k, shape, minval=lo, maxval=hi)  # noqa: E731
        parked = lambda n, row: jnp.stack([PARKED - 3.0 * jnp.arange(n), jnp.full((n,), PARKED - row)], -1)  # noqa: E731
        rows = jnp.array([[x, s * ROW_Y] for s in (-1, 1) for x in TREE_X], jnp.float32)
        trees = rows + u(ks[0], (X.N_TREES, 2), -TREE_JITTER, TREE_JITTER)
        crates = jnp.stack([u(ks[1], (X.N_CRATES,), 1.0, 7.0),
                            CRATE_Y * jnp.where(jnp.arange(X.N_CRATES) % 2 == 0, -1.0, 1.0)], -1)
        crate_yaw = u(ks[2], (X.N_CRATES,), -0.3, 0.3)
        human_x = u(ks[3], (X.N_HUMANS,), 2.0, WORK_X_MAX)
        human_y = u(ks[4], (X.N_HUMANS,), -1.0, 1.0)
        speed = u(ks[5], (X.N_HUMANS,), params.human_speed_min, params.human_speed_max)
        direction = jnp.where(jax.random.bernoulli(ks[6], 0.5, (X.N_HUMANS,)), 1.0, -1.0)
        lanes = jnp.array(LANE_X, jnp.float32) * jnp.ones((X.N_HUMANS, 2))
        apples = jnp.stack([u(ks[7], (X.N_APPLES,), LANE_X[0], WORK_X_MAX), u(ks[8], (X.N_APPLES,), -LANE_Y, LANE_Y)], -1)
        apples = apples[jnp.argsort(apples[:, 0])]
        base = jnp.array([0.0, 0.0, 0.0]) + u(ks[9], (3,), -1.0, 1.0) * jnp.array([0.0, 0.0, 0.2])
        if self.task in ("base_reach", "base_avoid"):
            base = jnp.concatenate([u(ks[9], (1,), 0.0, 1.0), u(ks[10], (1,), -0.8, 0.8),
                                    u(ks[11], (1,), -math.pi, math.pi)])
        if self.task == "base_avoid" and self.config.avoid_start == "lane":
            base = self._clear_start(ks[9], trees, crates, crate_yaw, jnp.stack([human_x, human_y], -1))
        if self.task == "base_reach":
            human_x, human_y, speed = parked(X.N_HUMANS, 0)[:, 0], jnp.full((X.N_HUMANS,), PARKED), 0.0 * speed
        if self.task == "base_avoid":
            apples = parked(X.N_APPLES, 6)
        if self.task in ("arm_reach", "arm_avoid"):
            base = jnp.zeros(3)
            trees, crates = parked(X.N_TREES, 0), parked(X.N_CRATES, 3)
            human_x, human_y = parked(X.N_HUMANS, 9)[:, 0], jnp.full((X.N_HUMANS,), PARKED - 9)
            speed = 0.0 * speed
            apples = parked(X.N_APPLES, 6)
        mount = jnp.array(X.ARM_MOUNT)
        if self.task == "arm_reach":
            r, phi = u(ks[7], (), 0.5, 0.95), u(ks[8], (), -math.pi, math.pi)
            apples = apples.at[0].set(mount + r * jnp.stack([jnp.cos(phi), jnp.sin(phi)]))
        if self.task == "arm_avoid":
            r, phi = u(ks[0], (), 0.55, 1.1), u(ks[1], (), -math.pi, math.pi)
            trees = trees.at[0].set(mount + r * jnp.stack([jnp.cos(phi), jnp.sin(phi)]))
            side = jnp.where(jax.random.bernoulli(ks[2], 0.5), 1.0, -1.0)
            human_x = human_x.at[0].set(u(ks[3], (), -2.0, 2.0))
            human_y = human_y.at[0].set(side * u(ks[4], (), 0.65, 1.0))
            speed = speed.at[0].set(u(ks[5], (), params.human_speed_min, params.human_speed_max))
            lanes = lanes.at[0].set(jnp.array([-2.0, 2.0]))
        layout = dict(trees=trees, crates=crates, crate_yaw=crate_yaw, human_x=human_x, human_y=human_y,
                      human_speed=speed * jnp.ones(X.N_HUMANS), human_dir=direction, human_lane=lanes,
                      apples=apples)
        # strong float32 everywhere: a weakly typed leaf (jnp.full of a Python float) turns strong
        # after the first auto-reset and would make jit trace the step a second time
        return {k: jnp.asarray(v).astype(jnp.float32) for k, v in layout.items()}, base.astype(jnp.float32)

    def _clear_start(self, key: jax.Array, trees: jax.Array, crates: jax.Array, crate_yaw: jax.Array,
                     humans: jax.Array, tries: int = 16) -> jax.Array:
        """float32 [3]: a platform pose (x, y, yaw) in the lane (`avoid_start="lane"`): the first
        of `tries` uniform draws whose platform is at least `START_CLEARANCE` from every
        trunk, human [.., 2] and crate, else the clearest draw."""
        kx, ky, kyaw = jax.random.split(key, 3)
        xy = jnp.stack([jax.random.uniform(kx, (tries,), minval=LANE_X[0], maxval=WORK_X_MAX),
                        jax.random.uniform(ky, (tries,), minval=-1.0, maxval=1.0)], -1)   # [tries, 2]
        caps = jnp.concatenate([trees, humans], 0)
        d = jax.vmap(lambda p: jnp.min(self._platform_distances(p, caps, crates, crate_yaw)))(xy)  # [tries]
        ok = d >= START_CLEARANCE
        i = jnp.where(jnp.any(ok), jnp.argmax(ok), jnp.argmax(d))
        yaw = jax.random.uniform(kyaw, (), minval=-math.pi, maxval=math.pi)
        return jnp.concatenate([xy[i], yaw[None]])

    def _mocap(self, data, info):
        """`data.mocap_pos` / `mocap_quat` for the obstacles, humans and (unpicked) apples."""
        z = lambda n, h: jnp.full((n, 1), h)  # noqa: E731
        pos = data.mocap_pos
        pos = pos.at[self._m_tree].set(jnp.concatenate([info["trees"], z(X.N_TREES, 0.0)], -1))
        humans = jnp.stack([info["human_x"], info["human_y"]], -1)
        pos = pos.at[self._m_human].set(jnp.concatenate([humans, z(X.N_HUMANS, 0.0)], -1))
        pos = pos.at[self._m_crate].set(jnp.concatenate([info["crates"], z(X.N_CRATES, X.CRATE_HALF[2])], -1))
        apple_z = jnp.where(info["picked"] > 0, -1.0, X.APPLE_RADIUS)[:, None]
        pos = pos.at[self._m_apple].set(jnp.concatenate([info["apples"], apple_z], -1))
        half = info["crate_yaw"] / 2
        quat = data.mocap_quat.at[self._m_crate].set(
            jnp.stack([jnp.cos(half), 0 * half, 0 * half, jnp.sin(half)], -1))
        return data.replace(mocap_pos=pos, mocap_quat=quat)

    # -- sensing -----------------------------------------------------------------------------

    def human_clearance(self, data, human_xy: jax.Array) -> jax.Array:
        """float32 [humans]: each human's clearance [m] to the robot (platform collider and arm
        links, the robot as in `data`) were they standing at `human_xy` [humans, 2]."""
        base_xy = data.qpos[self._q_base[:2]]
        platform = jnp.linalg.norm(human_xy - base_xy, axis=-1) - X.BASE_RADIUS - X.HUMAN_RADIUS
        origins = jnp.concatenate([data.xpos[self._links], data.site_xpos[self._ee][None]], 0)  # [7, 3]
        z = jnp.asarray(self._cap_z[X.N_TREES:])                                                # [humans, 2]
        bottom = jnp.concatenate([human_xy, z[:, :1]], -1)[None]
        top = jnp.concatenate([human_xy, z[:, 1:]], -1)[None]
        arm = G.segment_segment_distance(origins[:-1, None], origins[1:, None], bottom, top) \
            - self._link_radius[:, None] - X.HUMAN_RADIUS                                      # [6, humans]
        return jnp.minimum(platform, jnp.min(arm, 0))

    def clearance(self, data, info) -> jax.Array:
        """float32 []: the robot's smallest signed distance [m] to any obstacle (trunks, humans,
        crates; from the platform collider and every arm link), the robot as in `data` and the
        obstacles as in `info` (a state's `info`). At or below `touch_margin` it is touching."""
        s = self._sense(data, info)
        return jnp.minimum(jnp.min(s["d_links"]), s["d_base"])

    def _platform_distances(self, base_xy: jax.Array, cap_xy: jax.Array, crates: jax.Array,
                            crate_yaw: jax.Array) -> jax.Array:
        """float32 [obstacles]: signed distance [m] from the platform's collider at `base_xy` [2]
        to each trunk and human (`cap_xy` [caps, 2], in `_cap_radius`'s order), then each
        crate (`crates` [crates, 2], yaw `crate_yaw` [crates] [rad])."""
        d_caps = jnp.linalg.norm(cap_xy - base_xy, axis=-1) - X.BASE_RADIUS - self._cap_radius
        crate_c = jnp.concatenate([crates, jnp.full((X.N_CRATES, 1), X.CRATE_HALF[2])], -1)
        p = jnp.concatenate([jnp.broadcast_to(base_xy, (X.N_CRATES, 2)), crate_c[:, 2:]], -1)
        d_crates = G.point_box_distance(p, crate_c, crate_yaw, jnp.asarray(X.CRATE_HALF)) - X.BASE_RADIUS
        return jnp.concatenate([d_caps, d_crates])

    def _sense(self, data, info) -> dict:
        """Every geometric quantity the observation, reward and metrics need."""
        q = data.qpos
        base_xy, yaw = q[self._q_base[:2]], q[self._q_base[2]]
        humans = jnp.stack([info["human_x"], info["human_y"]], -1)
        cap_xy = jnp.concatenate([info["trees"], humans], 0)
        origins = jnp.concatenate([data.xpos[self._links], data.site_xpos[self._ee][None]], 0)  # [7, 3]
        a, b = origins[:-1, None], origins[1:, None]  # [6, 1, 3]
        bottom = jnp.concatenate([cap_xy, jnp.asarray(self._cap_z[:, :1])], -1)[None]  # [1, caps, 3]
        top = jnp.concatenate([cap_xy, jnp.asarray(self._cap_z[:, 1:])], -1)[None]
        d_caps = G.segment_segment_distance(a, b, bottom, top) - self._link_radius[:, None] - self._cap_radius
        crate_c = jnp.concatenate([info["crates"], jnp.full((X.N_CRATES, 1), X.CRATE_HALF[2])], -1)[None]
        d_crates = G.segment_box_distance(a, b, crate_c, info["crate_yaw"][None], jnp.asarray(X.CRATE_HALF)) \
            - self._link_radius[:, None]
        d_links = jnp.min(jnp.concatenate([d_caps, d_crates], 1), 1)  # [6]
        d_base_all = self._platform_distances(base_xy, cap_xy, info["crates"], info["crate_yaw"])  # [obstacles]
        d_base_caps = d_base_all[:_N_CAPS]
        obs_xy = jnp.concatenate([cap_xy, info["crates"]], 0)
        margin = self.config.touch_margin
        humans_at = slice(X.N_TREES, X.N_TREES + X.N_HUMANS)
        d_human = jnp.minimum(jnp.min(d_caps[:, humans_at]), jnp.min(d_base_caps[humans_at]))
        s = dict(base_xy=base_xy, yaw=yaw, origins=origins, ee=origins[-1],
                 d_links=d_links, link_touch=(d_links <= margin).astype(jnp.float32),
                 human_touch=(d_human <= margin).astype(jnp.float32),
                 d_base_all=d_base_all, d_base=jnp.min(d_base_all),
                 base_touch=(jnp.min(d_base_all) <= margin).astype(jnp.float32),
                 nearest=obs_xy[jnp.argmin(d_base_all)], obs_xy=obs_xy)
        if self.config.observe_humans:
            j = jnp.argmin(jnp.linalg.norm(humans - base_xy, axis=-1))
            v_human = jnp.stack([info["human_dir"][j] * info["human_speed"][j], jnp.zeros(())])
            s.update(human_rel=humans[j] - base_xy, human_vel=v_human - data.qvel[self._dof_base])
        return self._aim(s, info["target"], info)

    @staticmethod
    def _aim(s: dict, target: jax.Array, info: dict) -> dict:
        """`s` with the target apple's centre and its distances to the end-effector and platform."""
        apple = jnp.concatenate([info["apples"][target], jnp.array([X.APPLE_RADIUS])])
        return dict(s, apple=apple, d_ee=jnp.linalg.norm(apple - s["ee"]),
                    d_goal=jnp.linalg.norm(apple[:2] - s["base_xy"]))

    def _observe(self, s: dict, q: jax.Array) -> jax.Array:
        """The full task's observation or the worker's block of it (module docstring), clipped to
        the declared bounds."""
        yaw = s["yaw"]
        mount_w = s["base_xy"] + _rot(-yaw, jnp.asarray(X.ARM_MOUNT))
        mount = jnp.concatenate([mount_w, jnp.array([X.BASE_TOP])])

        def local(p):  # world [..., 3] -> platform frame relative to the arm mount
            d = p - mount
            return jnp.concatenate([_rot(yaw, d[..., :2]), d[..., 2:]], -1)

        joints = local(s["origins"][2:6]).reshape(-1) / ARM_NORM
        diff = local(s["apple"]) - local(s["ee"])
        to_apple = s["apple"][:2] - mount_w
        bearing = jnp.arctan2(to_apple[1], to_apple[0]) - yaw - q[self._q_arm[0]]
        bearing = jnp.arctan2(jnp.sin(bearing), jnp.cos(bearing)) / math.pi
        arm_reach = jnp.concatenate([joints, s["d_ee"][None] / ARM_NORM, diff / ARM_NORM, bearing[None]])
        nearest3 = jnp.argsort(s["d_base_all"])[:3]
        centres = jnp.concatenate([s["obs_xy"][nearest3], jnp.asarray(_OBSTACLE_Z)[nearest3, None]], -1)
        arm_avoid = jnp.concatenate([s["d_links"] / SENSE_ARM, jnp.max(s["link_touch"])[None], s["link_touch"],
                                     local(centres).reshape(-1) / SENSE_OBSTACLES])
        goal_w = s["apple"][:2] - s["base_xy"]
        reached = (s["d_goal"] <= self.config.base_reach).astype(jnp.float32)
        base_reach = jnp.concatenate([reached[None], s["d_goal"][None] / ORCHARD_NORM, goal_w / ORCHARD_NORM,
                                      _rot(yaw, goal_w) / ORCHARD_NORM])
        base_avoid = jnp.concatenate([s["d_base"][None] / SENSE_BASE, s["base_touch"][None],
                                      _rot(yaw, s["nearest"] - s["base_xy"]) / SENSE_BASE])
        blocks = [arm_reach, arm_avoid, base_reach, base_avoid]
        if self.config.observe_humans:
            blocks += [_rot(yaw, s["human_rel"]) / SENSE_BASE, _rot(yaw, s["human_vel"]) / HUMAN_SPEED_NORM]
        full = jnp.concatenate(blocks)
        bounds = self.full_observation_bounds()
        full = jnp.clip(full, bounds.low, bounds.high).astype(jnp.float32)
        if self.task == "orchard":
            return full
        a, b = self._block
        return full[a:b]

    # -- dynamics ----------------------------------------------------------------------------

    def _reset(self, key: jax.Array, params: OrchardParams) -> State:
        k_layout, k_arm = jax.random.split(key)
        info, base = self._layout(k_layout, params)
        info.update(t=jnp.zeros((), jnp.int32), target=jnp.zeros((), jnp.int32),
                    picked=jnp.zeros(X.N_APPLES), touching=jnp.zeros(()), arrived=jnp.zeros(()))
        qpos = jnp.zeros(self.mj_model.nq).at[self._q_base].set(base)
        arm = jnp.asarray(HOME) + jax.random.uniform(k_arm, (6,), minval=-0.1, maxval=0.1)
        qpos = qpos.at[self._q_arm].set(arm)
        data = kinematics(self.mjx_model, self._mocap(self.make_data(qpos), info))
        s = self._sense(data, info)
        info["arrived"] = (s["d_goal"] <= self.config.base_reach).astype(jnp.float32)
        info["touching"] = jnp.maximum(jnp.max(s["link_touch"]), s["base_touch"])
        info.update(ee=s["ee"], d_ee=s["d_ee"], d_goal=s["d_goal"])
        zero = jnp.zeros(())
        metrics = {k: zero for k in ("picked", "apples", "touching", "collision", "human_collision", "base_travel",
                                     "arm_path")}
        return State(data=data, obs=self._observe(s, qpos), reward=zero, done=zero, metrics=metrics,
                     info=info, params=params)

    def _step(self, state: State, action: jax.Array) -> State:
        cfg, info, data = self.config, dict(state.info), state.data
        full = jnp.zeros(8).at[self._actions].set(jnp.clip(action, -1.0, 1.0))
        yaw = data.qpos[self._q_base[2]]
        v = full[6] * cfg.base_speed
        arm = full[:6] * cfg.arm_speed
        if cfg.idle_arm == "stow":
            stow = jnp.clip(cfg.stow_gain * (jnp.asarray(HOME) - data.qpos[self._q_arm]), -cfg.arm_speed, cfg.arm_speed)
            arm = jnp.where(jnp.all(full[:6] == 0.0), stow, arm)
        ctrl = jnp.concatenate([jnp.stack([v * jnp.cos(yaw), v * jnp.sin(yaw), full[7] * cfg.base_turn]), arm])
        # the humans walk (stopping short of the robot if they yield), turning at their lane's ends
        x = info["human_x"] + info["human_dir"] * info["human_speed"] * self.dt
        if cfg.humans_yield:
            now = self.human_clearance(data, jnp.stack([info["human_x"], info["human_y"]], -1))
            ahead = self.human_clearance(data, jnp.stack([x, info["human_y"]], -1))
            x = jnp.where((ahead < cfg.human_yield_gap) & (ahead < now), info["human_x"], x)
        lo, hi = info["human_lane"][:, 0], info["human_lane"][:, 1]
        turn = (x > hi) | (x < lo)
        info["human_x"] = jnp.clip(x, lo, hi)
        info["human_dir"] = jnp.where(turn, -info["human_dir"], info["human_dir"])
        data = self.physics_step(self._mocap(data, info), ctrl)
        s = self._sense(data, info)
        touch_goal = (s["d_ee"] <= PICK_DISTANCE).astype(jnp.float32)
        arrived = (s["d_goal"] <= cfg.base_reach).astype(jnp.float32)
        touching = jnp.maximum(jnp.max(s["link_touch"]), s["base_touch"])
        d_links = jnp.clip(s["d_links"] / SENSE_ARM, 0.0, 1.0)
        d_base = jnp.clip(s["d_base"] / SENSE_BASE, 0.0, 1.0)
        collision = touching * (1.0 - state.info["touching"])
        metrics = {"picked": jnp.zeros(()), "touching": touching, "collision": collision,
                   "human_collision": collision * s["human_touch"],
                   "base_travel": jnp.linalg.norm(s["base_xy"] - state.data.qpos[self._q_base[:2]]),
                   "arm_path": jnp.linalg.norm(s["ee"] - state.info["ee"])}
        done = jnp.zeros(())
        if self.task == "arm_reach":
            reward, done = -s["d_ee"] / ARM_NORM + touch_goal, touch_goal
        elif self.task == "arm_avoid":
            reward = jnp.sum(d_links) - jnp.max(s["link_touch"])
        elif self.task == "base_reach":
            reward, done = -s["d_goal"] / ORCHARD_NORM + arrived, arrived
        elif self.task == "base_avoid":
            reward = d_base - s["base_touch"]
        else:
            k = info["target"]
            phi_old = -(state.info["d_ee"] / ARM_NORM + state.info["d_goal"] / ORCHARD_NORM)
            phi_new = -(s["d_ee"] / ARM_NORM + s["d_goal"] / ORCHARD_NORM)
            # the arrival bonus is paid once per apple: driving out and back in earns nothing
            # (info["arrived"]: paid for the current target; reset when it is picked)
            bonus = cfg.apple_bonus * touch_goal + arrived * (1.0 - state.info["arrived"])
            avoid = jnp.mean(d_links) - 1.0 + d_base - 1.0
            reward = bonus - cfg.touch_penalty * touching + (phi_new - phi_old) + cfg.avoid_weight * avoid
            info["picked"] = info["picked"].at[k].max(touch_goal)
            done = (jnp.sum(info["picked"]) >= X.N_APPLES).astype(jnp.float32)
            info["target"] = jnp.minimum(k + touch_goal.astype(jnp.int32), X.N_APPLES - 1)
            metrics["picked"] = touch_goal
            s = self._aim(s, info["target"], info)
            data = self._mocap(data, info)  # a picked apple leaves the scene now
            info["arrived"] = jnp.maximum(state.info["arrived"], arrived) * (1.0 - touch_goal)
        if self.task != "orchard" and self.task.endswith("reach"):
            metrics["picked"] = touch_goal if self.task == "arm_reach" else arrived
        metrics["apples"] = state.metrics["apples"] + metrics["picked"]
        info.update(t=state.info["t"] + 1, touching=touching, ee=s["ee"],
                    d_ee=s["d_ee"], d_goal=s["d_goal"])
        return state.replace(data=data, obs=self._observe(s, data.qpos), reward=reward, done=done,
                             metrics=metrics, info=info)
