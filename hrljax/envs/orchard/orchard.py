"""The orchard (the orchard study, docs/studies/orchard.md): a 6-DOF arm on a mobile platform picks up
fallen apples among trees, walking human workers and crates. Simulated by MJX.

A robot base and five thin tasks (the registry names `orchard` and `orchard_<task>`): the
platform and arm, the scene and the senses are `OrchardBase` (`base`, `scene`, `sensing`); each
task is a small class in `tasks/` with its scene changes, reward terms and termination.
`OrchardEnv(task, config)` builds one:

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
  relative to the arm mount, norm. by `ARM_NORM` (the study's "joints 2–6": joint 2's origin
  never moves in that frame, so the four moving origins are the 12 numbers); 1: end-effector to
  apple distance, norm. `ARM_NORM`; 4: the apple minus the end-effector in the platform
  frame (3, norm. `ARM_NORM`) and the apple's bearing from the arm's j1 direction (1, /π).
* arm avoid [17:39] — 6: each link's distance to its nearest obstacle, norm. `SENSE_ARM`;
  1: any link touching; 6: per-link touching flags; 9: centres of the three obstacles nearest
  the platform, relative to the arm mount in the platform frame, norm. `SENSE_OBSTACLES`.
* base reach [39:45] — 1: the platform is within `base_reach` of the apple ("goal touched");
  1: platform-to-apple distance norm. `ORCHARD_NORM`; 4: the apple minus the platform,
  twice (the study's word): in the world frame and in the platform frame, norm. `ORCHARD_NORM`.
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
* `orchard` (the task reward of the managers and the flat baselines, the study's "combined
  reward"): +`apple_bonus` (10) per apple picked, +1 the first time the platform arrives near each target apple
  (once per apple: a first pipeline run's flat DDPG learned to drive in and out for it),
  −`touch_penalty` (1) per step in which anything touches, the reach terms as progress `Φ(s′) − Φ(s)` with
  `Φ = −(d_ee + d_base)` measured to the same apple on both sides, and `avoid_weight` ×
  the avoid terms shifted to be ≤ 0 (`mean_links d_link − 1 + d_nearest − 1`). Progress instead
  of raw `−d` because a raw distance would punish every pick (the next apple is farther); it is
  potential-based shaping (Ng, Harada & Russell 1999), which keeps the optimal policy.
  Why 10 per apple and `avoid_weight` 0.02 (fixed policies over the trained
  workers; script and record: `git show d3935bf^:benchmarks/orchard_rewards.json`). Under +1 and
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

**Reward terms**: each task's reward is a dict of named terms, each scaled from this config
(`apple_bonus`, `touch_penalty`, `avoid_weight`; 1 for a term without a field) and summed; each
scaled term is logged every step as `reward/<term>` (`tasks/`' docstrings name them) and
summed per episode in training logs with `picked`, `collision` and `human_collision`
(`Env.episode_metrics`).

**Metrics** per step: `picked` (apple picked this step), `apples` (picked so far),
`touching` (any contact), `collision` (a contact that was not there the step before),
`human_collision` (a collision in which a walking human is touched: they walk into the robot),
`base_travel` [m] and `arm_path` [m] (end-effector displacement).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from hrljax.envs.orchard import build_xml as X
from hrljax.envs.orchard.base import OrchardBase
from hrljax.envs.orchard.constants import (
    ARM_ACTIONS,
    ARM_NORM,
    BASE_ACTIONS,
    CRATE_Y,
    HOME,
    HUMAN_OBS,
    HUMAN_SPEED_NORM,
    LANE_X,
    LANE_Y,
    OBS_BLOCKS,
    OBS_SIZE,
    ORCHARD_NORM,
    PARKED,
    PICK_DISTANCE,
    ROW_Y,
    SENSE_ARM,
    SENSE_BASE,
    SENSE_OBSTACLES,
    START_CLEARANCE,
    TASK_ACTIONS,
    TASKS,
    TREE_JITTER,
    TREE_X,
    WORK_X_MAX,
    WORKER_ORDER,
    OrchardParams,
)
from hrljax.envs.orchard.tasks import TASK_CLASSES
from hrljax.validation import validate


@dataclasses.dataclass(frozen=True)
class OrchardConfig:
    """Construction-time settings (`hrljax.make("orchard", base_speed=0.5)`)."""

    episode_length: int = 600
    """Time limit [control steps] (dt = 0.1 s): 600 for the full task, 100 for the arm workers
    and 200 for the base workers (their registered defaults)."""
    n_frames: int = 5
    """Physics substeps per control step (timestep 0.02 s)."""
    physics: str = "default"
    """Physics backend: `mjx`, `c` (the MuJoCo C library through a callback), `auto` (C on a CPU,
    MJX on GPU/TPU) or `default` (the `HRLJAX_PHYSICS` environment variable, else `mjx`); see
    docs/backends.md."""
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
        validate(self)  # types, finiteness and each field's range (hrljax.validation)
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


def harvest_rule(obs: jax.Array, base_clearance: float = 0.3, arm_clearance: float = 0.1) -> jax.Array:
    """A hand-written selector over the four workers, the reference a learned manager is
    measured against (`rule` in `benchmarks/orchard/result.md`): which worker the obvious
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


def OrchardEnv(task: str = "orchard", config: OrchardConfig | None = None) -> OrchardBase:
    """The orchard task `task` (one of `TASKS`) under `config` (default `OrchardConfig()`):
    an instance of its class in `tasks/` (`TASK_CLASSES`), all `OrchardBase`s. (Named like a
    class: it was the one class of all five tasks, and callers still build tasks by name.)"""
    if task not in TASK_CLASSES:
        raise ValueError(f"task={task!r}: expected one of {', '.join(TASKS)}")
    return TASK_CLASSES[task](OrchardConfig() if config is None else config)


__all__ = ["ARM_ACTIONS", "ARM_NORM", "BASE_ACTIONS", "CRATE_Y", "HOME", "HUMAN_OBS", "HUMAN_SPEED_NORM", "LANE_X", "LANE_Y", "OBS_BLOCKS", "OBS_SIZE", "ORCHARD_NORM", "OrchardBase", "OrchardConfig", "OrchardEnv", "OrchardParams", "PARKED", "PICK_DISTANCE", "ROW_Y", "SENSE_ARM", "SENSE_BASE", "SENSE_OBSTACLES", "START_CLEARANCE", "TASKS", "TASK_ACTIONS", "TASK_CLASSES", "TREE_JITTER", "TREE_X", "WORKER_ORDER", "WORK_X_MAX", "harvest_rule", "nearest_human"]
