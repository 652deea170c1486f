"""The Panda of the Panda study (docs/studies/panda.md): reach a target with the end-effector while
a box obstacle moves around the workspace. Simulated by MJX.

A robot base and three thin tasks (registry names `panda_<task>`): the arm, the scene and the
obstacle are `PandaBase` (`base`, `scene`); each task is a small class in `tasks/` with its
state and reward terms. `PandaEnv(task, config)` builds one:

* `reach_avoid` — the monolithic controller's env: state 20, `r = R_t + R_o + R_s` with
  `p_o = p_s = 4`;
* `avoid` — the avoiding sub-controller's env: the same state and reward with `p_o = p_s = 10`;
* `reach` — the reaching sub-controller's env: state 17 (no obstacle vector), `r = R_t + R_s`
  with `p_s = 4`.

**Action**: float32 [7] in [−1, 1], joint velocity commands `a_i · v_max,i` [rad/s] with the
published limits `VELOCITY_LIMITS` (out-of-range actions are clipped; the
velocity servos' command range enforces the limits once more). Like the robot's own controller,
the env also limits each command so that the joint stops at its range in one control step
instead of running into it. That is what holds the joint ranges: the model has no limit
constraints (`FLAGS`: they changed no trajectory's excursion past a range, threw
joints past their speed limits, and cost a quarter of the MJX step).
Control step 50 ms.

**State** (the Panda study, eq. 4.5): joint positions (7) [rad], joint velocities (7) [rad/s], the
vector from the end-effector to the target (3) [m] and, except for `reach`, from the
end-effector to the obstacle's centre (3) [m]. Unnormalised, as in the seed: every entry is
O(1) already; observations are clipped to the declared bounds.

**Rewards** (eqs. 4.1–4.4): `R_t = −d_T` (end-effector to target [m]); `R_o = −p_o` on a
collision; `R_s = p_s` if `d_T < τ_s` and no collision. `d_min` is the exact minimum
distance between any of the robot's capsules and the obstacle box (negative: penetration), and a
*collision* is `d_min < τ_o` — the condition the study's hybrid controller halts on — or a
moving capsule below the table top: the model has no table contact (`.build_xml`), so
going through the table is penalised like touching the obstacle instead of being impossible.

**Success** (the Panda study, Algorithm 4): an episode succeeds once `success_steps` consecutive steps
satisfy the `R_s` condition. In training, episodes are not cut short by success or collision
(as in the study's training loop); both are recorded once per episode in the metrics. The study's
*test* (Algorithm 4) ends an episode with its success, so a collision after it is never seen:
`PandaConfig.end_on_success`, set by `evaluation_env`, which every evaluation uses.

**Scene**: the arm at the origin starts each episode in Franka's ready pose; the target is drawn
uniformly in `TARGET_REGION` (in front of the robot); the obstacle moves in a straight line
to a waypoint drawn in the larger `OBSTACLE_REGION` at a speed drawn in
`[0, obstacle_speed_max]` m/s, then draws the next one. The obstacle is **not** reset between
episodes: its position, waypoint, speed and random key carry over through an auto-reset
(`PandaEnv.carry_over`), so only the very first reset places it. The study gives no region
sizes; the thesis's real set-up tracks objects standing on a table (AprilTags on the objects and
the table), so both regions lie on the table, and the obstacle can stand between the arm and
every target, or on it. `PandaConfig.blocked_share` and `beside_share` (default 0) put the
target behind the obstacle, or beside it, in those shares of episodes, to train on more scenes
that need avoiding.

**Fixed scenarios** (`params.scenario = 1`): the target is `params.target` and the obstacle
shuttles between `params.obstacle_start` and `params.obstacle_end` at `params.obstacle_speed`,
with no clearance rule (`TARGET_CLEARANCE`: the scenarios are meant to be hard)
(starting at the start on every reset, also an auto-reset). `SCENARIOS` holds five hard ones: the obstacle
crosses the straight path from the ready pose's end-effector to the target.

**Metrics** per step: `success` and `collision` (1 on the first such step of the episode),
`colliding` (this step), `d_min` and `d_target` [m], the reward terms `r_t`, `r_o`, `r_s`,
and `table` (1 when a moving capsule dips below the table top, a collision too). Each
reward term is logged as `reward/<term>` too (`r_t`, `r_o`, `r_s`, as the task has them: they
add up to the reward) and summed per episode in training logs (`Env.episode_metrics`).
"""

from __future__ import annotations

import dataclasses

from hrljax.envs.panda.base import PandaBase
from hrljax.envs.panda.scene import (
    N_TARGET_DRAWS,
    OBSTACLE_REGION,
    SCENARIOS,
    TARGET_CLEARANCE,
    TARGET_REGION,
    TASKS,
    VECTOR_BOUND,
    PandaParams,
    scenario_params,
)
from hrljax.envs.panda.tasks import TASK_CLASSES
from hrljax.validation import validate


@dataclasses.dataclass(frozen=True)
class PandaConfig:
    """Construction-time settings (`hrljax.make("panda_reach_avoid", tau_o=0.05)`)."""

    episode_length: int = 150
    """Time limit [control steps] of 50 ms (7.5 s)."""
    n_frames: int = 2
    """Physics substeps per control step (timestep 0.025 s)."""
    physics: str = "default"
    """Physics backend: `mjx`, `c` (the MuJoCo C library through a callback), `auto` (C on a CPU,
    MJX on GPU/TPU) or `default` (the `HRLJAX_PHYSICS` environment variable, else `mjx`); see
    docs/backends.md."""
    tau_o: float = 0.05
    """τ_o [m]: `d_min` below this is a collision (R_o, the success condition, the hybrid's halt);
    the study trains with 0.05 and 0.1."""
    tau_s: float = 0.05
    """τ_s [m]: the end-effector within this of the target is a successful step (the study gives
    no value)."""
    p_o: float = 4.0
    """Collision penalty p_o (4 monolithic, 10 avoiding; unused by `reach`)."""
    p_s: float = 4.0
    """Success reward p_s (4 monolithic and reaching, 10 avoiding)."""
    success_steps: int = 30
    """Consecutive successful steps that make an episode a success (the Panda study, Algorithm 4)."""
    obstacle_speed_max: float = 0.04
    """Fastest obstacle speed drawn [m/s] (the study's range is [0, 0.04])."""
    blocked_share: float = 0.0
    """Random scenes: the share of episodes whose target is drawn *behind* the obstacle — of the
    `N_TARGET_DRAWS` candidates clear of it, the one whose horizontal line from the ready
    pose's end-effector passes closest to the obstacle's centre. 0 (the default, the Panda study's
    scenes): every target is the first clear candidate. A training-distribution knob (more
    episodes that need avoiding); evaluation uses 0. Measured (monolithic DDPG, 5 seeds, 400k
    steps, experiments/README.md): training with 1.0 made the controller worse on the default
    scenes, 54 % success and 22 % collisions against 97 % and 10 %."""
    beside_share: float = 0.0
    """Random scenes: the share of episodes whose target is drawn *beside* the obstacle — of the
    `N_TARGET_DRAWS` candidates clear of it, the nearest one, so that the hand held at the
    target has the box within reach of its fingers' span and must be turned away from it. Drawn
    after `blocked_share` (the two shares add up to at most 1). 0 (the default, the Panda study's
    scenes): every target is the first clear candidate. A training-distribution knob; evaluation
    uses 0. Why it exists: of the trained monolithic controller's collisions (whole episodes),
    74 % happen with the end-effector already at the target, 63 % of them with the hand capsule
    (the hand model before Franka's capsules, `CAPSULES`),
    the box 20–28 cm from the target (`experiments/panda_collisions.py`). Measured (monolithic
    DDPG, 5 seeds, 400k steps, experiments/README.md): 0.5 gave 97.8 % success and 8.0 % collisions
    against 96.8 % and 10.6 % by default (the Panda study's test), a gap inside the seeds' spread."""

    reward_margin: float = 0.0
    """Extra clearance [m] the *reward* asks for: `R_o` applies, and `R_s` is withheld, while
    `d_min < τ_o + reward_margin`. The collision and success metrics (and the hybrid's halt) stay
    at τ_o, so a controller trained with a margin is tested like every other. 0 (the default):
    the study's reward. A training knob, like training at the study's larger τ_o = 100 mm while
    testing at 50 mm; evaluation uses 0. Measured (monolithic DDPG, 5 seeds, 400k steps, the hand
    model before Franka's capsules, experiments/README.md): trained at τ_o = 100 mm (the reward
    of a 50 mm margin), tested at 50 mm, obstacle collisions fell to 4.0 % of episodes and none at the
    target, but table dips rose to 9 % and success fell to 76 %; with `normalise_obs` too,
    81 % success and 8.4 % collisions (6.2 % table dips)."""
    end_on_success: bool = False
    """End the episode (`done = 1`) on the step it succeeds, as the Panda study's test does
    (Algorithm 4: "End the episode with success"). False, the default, is its training loop, which
    runs every episode to the time limit. `evaluation_env` sets it for evaluation."""

    def __post_init__(self):
        validate(self)  # types, finiteness and each field's range (hrljax.validation)
        for name in ("episode_length", "n_frames", "success_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}={getattr(self, name)!r}: expected an integer >= 1")
        for name in ("tau_o", "tau_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}={getattr(self, name)!r}: expected > 0 [m]")
        for name in ("p_o", "p_s", "obstacle_speed_max", "reward_margin"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name}={getattr(self, name)!r}: expected >= 0")
        for name in ("blocked_share", "beside_share"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name}={getattr(self, name)!r}: expected a share in [0, 1]")
        if self.blocked_share + self.beside_share > 1.0 + 1e-9:
            raise ValueError(f"blocked_share={self.blocked_share!r} + beside_share={self.beside_share!r}: "
                             "expected shares that add up to at most 1")


def PandaEnv(task: str = "reach_avoid", config: PandaConfig | None = None) -> PandaBase:
    """The Panda task `task` (one of `TASKS`) under `config` (default `PandaConfig()`): an
    instance of its class in `tasks/` (`TASK_CLASSES`), all `PandaBase`s. (Named like a class:
    it was the one class of all three tasks, and callers still build tasks by name.)"""
    if task not in TASK_CLASSES:
        raise ValueError(f"task={task!r}: expected one of {', '.join(TASKS)}")
    return TASK_CLASSES[task](PandaConfig() if config is None else config)


def evaluation_env(env: PandaBase) -> PandaBase:
    """`env` as the Panda study tests a controller (Algorithm 4): on its random scenes
    (`blocked_share = beside_share = reward_margin = 0`: those are training knobs) and with episodes that end
    on success (`PandaConfig.end_on_success`). Every Panda evaluation runs on this."""
    cfg = dataclasses.replace(env.config, blocked_share=0.0, beside_share=0.0, reward_margin=0.0, end_on_success=True)
    return PandaEnv(env.task, cfg)


__all__ = ["N_TARGET_DRAWS", "OBSTACLE_REGION", "SCENARIOS", "TARGET_CLEARANCE", "TARGET_REGION", "TASKS", "TASK_CLASSES",
           "VECTOR_BOUND", "PandaBase", "PandaConfig", "PandaEnv", "PandaParams", "evaluation_env", "scenario_params"]
