"""The Panda of the Panda study (docs/studies/panda.md): reach a target with the end-effector while
a box obstacle moves around the workspace. Simulated by MJX.

One class, three tasks (registry names `panda_<task>`):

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
*collision* is `d_min < τ_o` — the condition the seed's hybrid controller halts on — or a
moving capsule below the table top: the model has no table contact (`.build_xml`), so
going through the table is penalised like touching the obstacle instead of being impossible.

**Success** (the Panda study, Algorithm 4): an episode succeeds once `success_steps` consecutive steps
satisfy the `R_s` condition. In training, episodes are not cut short by success or collision
(as in the seed's training loop); both are recorded once per episode in the metrics. The seed's
*test* (Algorithm 4) ends an episode with its success, so a collision after it is never seen:
`PandaConfig.end_on_success`, set by `evaluation_env`, which every evaluation uses.

**Scene**: the arm at the origin starts each episode in Franka's ready pose; the target is drawn
uniformly in `TARGET_REGION` (in front of the robot); the obstacle moves in a straight line
to a waypoint drawn in the larger `OBSTACLE_REGION` at a speed drawn in
`[0, obstacle_speed_max]` m/s, then draws the next one. The obstacle is **not** reset between
episodes: its position, waypoint, speed and random key carry over through an auto-reset
(`PandaEnv.carry_over`), so only the very first reset places it. The seed gives no region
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
and `table` (1 when a moving capsule dips below the table top, a collision too).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from hrljax.envs import geometry as G
from hrljax.envs.base import Bounds, State, WorkerSpec
from hrljax.envs.mjx_env import MjxEnv, kinematics
from hrljax.envs.panda import build_xml as X

TASKS = ("reach_avoid", "avoid", "reach")
"""The three tasks; the registry name is `panda_<task>`."""
TARGET_REGION = ((0.35, -0.3, 0.05), (0.65, 0.3, 0.15))
"""Box `(low, high)` [m] the target is drawn in: the seed's dark grey area of the table, up to
15 cm above it."""
OBSTACLE_REGION = ((0.15, -0.6, X.OBSTACLE_HALF[2]), (0.8, 0.6, X.OBSTACLE_HALF[2]))
"""Box `(low, high)` [m] of the obstacle's waypoints: the seed's light grey area of the table,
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


@dataclasses.dataclass(frozen=True)
class PandaConfig:
    """Construction-time settings (`hrljax.make("panda_reach_avoid", tau_o=0.05)`)."""

    episode_length: int = 150
    """Time limit [control steps] of 50 ms (7.5 s)."""
    n_frames: int = 2
    """Physics substeps per control step (timestep 0.025 s)."""
    tau_o: float = 0.05
    """τ_o [m]: `d_min` below this is a collision (R_o, the success condition, the hybrid's halt);
    the seed trains with 0.05 and 0.1."""
    tau_s: float = 0.05
    """τ_s [m]: the end-effector within this of the target is a successful step (the seed gives
    no value)."""
    p_o: float = 4.0
    """Collision penalty p_o (4 monolithic, 10 avoiding; unused by `reach`)."""
    p_s: float = 4.0
    """Success reward p_s (4 monolithic and reaching, 10 avoiding)."""
    success_steps: int = 30
    """Consecutive successful steps that make an episode a success (the Panda study, Algorithm 4)."""
    obstacle_speed_max: float = 0.04
    """Fastest obstacle speed drawn [m/s] (the seed's range is [0, 0.04])."""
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
    the seed's reward. A training knob, like training at the seed's larger τ_o = 100 mm while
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


class PandaEnv(MjxEnv):
    """One of the three Panda tasks; see the module docstring."""

    def __init__(self, task: str = "reach_avoid", config: PandaConfig = PandaConfig()):
        if task not in TASKS:
            raise ValueError(f"task={task!r}: expected one of {', '.join(TASKS)}")
        super().__init__(X.XML_PATH, config.n_frames)
        self.task, self.config = task, config
        m = self.mj_model

        def bid(name):
            i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
            if i < 0:
                raise ValueError(f"{self.xml_path}: no body {name!r}; run `make xml`")
            return i

        self._cap_body = np.array([bid(b) for b, *_ in X.CAPSULES], np.int32)
        self._cap_a = np.array([a for _, a, _, _ in X.CAPSULES], np.float32)
        self._cap_b = np.array([b for _, _, b, _ in X.CAPSULES], np.float32)
        self._cap_r = np.array([r for *_, r in X.CAPSULES], np.float32)
        self._ee = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ee")
        self._m_target = int(m.body_mocapid[bid("target")])
        self._m_obstacle = int(m.body_mocapid[bid("obstacle")])
        self._vmax = np.array(X.VELOCITY_LIMITS, np.float32)
        self._q_lo, self._q_hi = (np.array(x, np.float32) for x in zip(*X.JOINT_LIMITS))
        self._moving = np.array([b != "world" for b, *_ in X.CAPSULES])
        d = mujoco.MjData(m)
        d.qpos[:] = X.READY
        mujoco.mj_kinematics(m, d)
        self._ready_ee = np.array(d.site_xpos[self._ee], np.float32)

    # -- declared spaces ---------------------------------------------------------------------

    @property
    def observation_bounds(self) -> Bounds:
        """Joint ranges, ±1.05 × the speed limits, ±`VECTOR_BOUND` for the vectors."""
        q = np.array(X.JOINT_LIMITS, np.float32)
        n_vec = 3 if self.task == "reach" else 6
        low = np.concatenate([q[:, 0], -1.05 * self._vmax, -VECTOR_BOUND * np.ones(n_vec)])
        high = np.concatenate([q[:, 1], 1.05 * self._vmax, VECTOR_BOUND * np.ones(n_vec)])
        return Bounds(low=low, high=high)

    @property
    def action_bounds(self) -> Bounds:
        """[−1, 1] per joint (fractions of its speed limit)."""
        return Bounds(low=[-1.0] * 7, high=[1.0] * 7)

    @property
    def episode_length(self) -> int:
        """Time limit [control steps]."""
        return self.config.episode_length

    @property
    def workers(self) -> tuple[WorkerSpec, ...] | None:
        """`reach_avoid`'s two sub-controllers (the hybrid's): reaching on `panda_reach` (the
        first 17 state entries) and avoiding on `panda_avoid` (all 20); both drive all 7 joints."""
        if self.task != "reach_avoid":
            return None
        joints = tuple(range(7))
        return (WorkerSpec("reach", "panda_reach", tuple(range(17)), joints),
                WorkerSpec("avoid", "panda_avoid", tuple(range(20)), joints))

    @property
    def episode_metrics(self) -> tuple[str, ...]:
        """Summed per episode in training logs: success and collision (rates), `d_min` and
        `d_target` (÷ episode length: the averages of the Panda study's Figure 6.6), `table`."""
        return ("success", "collision", "d_min", "d_target", "table")

    def default_params(self) -> PandaParams:
        """Random scenes (`scenario = 0`); the fixed-scenario fields hold scenario 0's values."""
        return scenario_params(0).replace(scenario=jnp.float32(0.0))

    # -- geometry ----------------------------------------------------------------------------

    def capsules(self, data: mjx.Data) -> tuple[jax.Array, jax.Array]:
        """World endpoints `(a, b)` [n_capsules, 3] [m] of the robot's capsules (after kinematics)."""
        pos, mat = data.xpos[self._cap_body], data.xmat[self._cap_body]
        a = pos + jnp.einsum("nij,nj->ni", mat, self._cap_a)
        b = pos + jnp.einsum("nij,nj->ni", mat, self._cap_b)
        return a, b

    def d_min(self, data: mjx.Data, obstacle: jax.Array, capsules=None) -> jax.Array:
        """Exact minimum distance [m] from any robot capsule to the obstacle box centred at
        `obstacle` [3] (negative: penetration depth); `capsules`: `capsules` if already
        computed."""
        a, b = self.capsules(data) if capsules is None else capsules
        d = G.segment_box_distance(a, b, obstacle, jnp.zeros(()), jnp.asarray(X.OBSTACLE_HALF)) - self._cap_r
        return jnp.min(d)

    # -- the obstacle ------------------------------------------------------------------------

    def _draw_leg(self, key: jax.Array) -> tuple[jax.Array, jax.Array]:
        """A random waypoint [3] in `OBSTACLE_REGION` and speed [] [m/s]."""
        k_w, k_s = jax.random.split(key)
        lo, hi = (jnp.asarray(x, jnp.float32) for x in OBSTACLE_REGION)
        waypoint = jax.random.uniform(k_w, (3,), minval=lo, maxval=hi)
        speed = jax.random.uniform(k_s, (), maxval=self.config.obstacle_speed_max)
        return waypoint, speed

    def _move_obstacle(self, info: dict, params: PandaParams) -> dict:
        """`info` with the obstacle one control step further along its path."""
        pos, goal, speed = info["obstacle"], info["waypoint"], info["obstacle_speed"]
        gap = goal - pos
        dist = jnp.linalg.norm(gap)
        step = speed * self.dt
        arrived = dist <= step
        pos = jnp.where(arrived, goal, pos + gap / jnp.maximum(dist, 1e-9) * step)
        fixed = params.scenario > 0.5
        # random scenes: stop short of the target's clearance and turn to a new waypoint
        blocked = (~fixed) & (jnp.linalg.norm(pos[:2] - info["target"][:2]) < TARGET_CLEARANCE)
        blocked &= jnp.linalg.norm(pos[:2] - info["target"][:2]) < jnp.linalg.norm(info["obstacle"][:2] - info["target"][:2])
        pos = jnp.where(blocked, info["obstacle"], pos)
        arrived |= blocked
        key, k_leg = jax.random.split(info["obstacle_key"])
        random_goal, random_speed = self._draw_leg(k_leg)
        # fixed scenario: shuttle between the two ends at the given speed
        other_end = jnp.where(jnp.allclose(goal, params.obstacle_end), params.obstacle_start, params.obstacle_end)
        new_goal = jnp.where(fixed, other_end, random_goal)
        new_speed = jnp.where(fixed, params.obstacle_speed, random_speed)
        return dict(info, obstacle=pos, obstacle_key=key, waypoint=jnp.where(arrived, new_goal, goal),
                    obstacle_speed=jnp.where(arrived, new_speed, speed))

    def _mocap(self, data: mjx.Data, info: dict) -> mjx.Data:
        pos = data.mocap_pos.at[self._m_target].set(info["target"]).at[self._m_obstacle].set(info["obstacle"])
        return data.replace(mocap_pos=pos)

    # -- sensing -----------------------------------------------------------------------------

    def _sense(self, data: mjx.Data, info: dict) -> dict:
        ee = data.site_xpos[self._ee]
        a, b = self.capsules(data)
        lowest = jnp.minimum(a[:, 2], b[:, 2]) - self._cap_r
        table = jnp.any((lowest < 0.0) & self._moving).astype(jnp.float32)
        return dict(ee=ee, d_target=jnp.linalg.norm(info["target"] - ee), d_min=self.d_min(data, info["obstacle"], (a, b)),
                    table=table)

    def _observe(self, data: mjx.Data, info: dict, s: dict) -> jax.Array:
        parts = [data.qpos, data.qvel, info["target"] - s["ee"]]
        if self.task != "reach":
            parts.append(info["obstacle"] - s["ee"])
        bounds = self.observation_bounds
        return jnp.clip(jnp.concatenate(parts), bounds.low, bounds.high).astype(jnp.float32)

    # -- dynamics ----------------------------------------------------------------------------

    def _pick_target(self, draws: jax.Array, obstacle: jax.Array, params: PandaParams,
                     blocked: jax.Array, beside: jax.Array) -> jax.Array:
        """The first of the candidate targets `draws` [N, 3] clear of the `obstacle` [3]
        (`TARGET_CLEARANCE`; the farthest if none is) — or, if `blocked` (bool []), the
        clear one whose path from the ready pose's end-effector passes closest to the obstacle
        (`PandaConfig.blocked_share`), or, if `beside` (bool []), the clear one nearest the
        obstacle (`PandaConfig.beside_share`) — or the fixed scenario's target."""
        gap = jnp.linalg.norm(draws[:, :2] - obstacle[:2], axis=-1)
        clear = gap >= TARGET_CLEARANCE
        first = jnp.where(jnp.any(clear), jnp.argmax(clear), jnp.argmax(gap))
        start = jnp.broadcast_to(jnp.asarray(self._ready_ee[:2]), draws[:, :2].shape)
        off_path = G.point_segment_distance(obstacle[:2], start, draws[:, :2])
        nearest_clear = lambda score: jnp.where(jnp.any(clear), jnp.argmin(jnp.where(clear, score, jnp.inf)), first)  # noqa: E731
        pick = jnp.where(blocked, nearest_clear(off_path), jnp.where(beside, nearest_clear(gap), first))
        return jnp.where(params.scenario > 0.5, params.target, draws[pick]).astype(jnp.float32)

    def _reset(self, key: jax.Array, params: PandaParams) -> State:
        k_target, k_obstacle, k_leg, k_run, k_blocked = jax.random.split(key, 5)
        fixed = params.scenario > 0.5
        lo, hi = (jnp.asarray(x, jnp.float32) for x in TARGET_REGION)
        draws = jax.random.uniform(k_target, (N_TARGET_DRAWS, 3), minval=lo, maxval=hi)
        olo, ohi = (jnp.asarray(x, jnp.float32) for x in OBSTACLE_REGION)
        obstacle = jnp.where(fixed, params.obstacle_start, jax.random.uniform(k_obstacle, (3,), minval=olo, maxval=ohi))
        waypoint, speed = self._draw_leg(k_leg)
        u = jax.random.uniform(k_blocked)  # one draw decides the target rule: behind, beside or first clear
        blocked = u < self.config.blocked_share
        beside = (~blocked) & (u < self.config.blocked_share + self.config.beside_share)
        info = dict(
            t=jnp.zeros((), jnp.int32), target=self._pick_target(draws, obstacle, params, blocked, beside),
            target_draws=draws, blocked=blocked, beside=beside,
            obstacle=obstacle.astype(jnp.float32),
            waypoint=jnp.where(fixed, params.obstacle_end, waypoint).astype(jnp.float32),
            obstacle_speed=jnp.where(fixed, params.obstacle_speed, speed).astype(jnp.float32),
            obstacle_key=k_run, streak=jnp.zeros(()), succeeded=jnp.zeros(()), collided=jnp.zeros(()),
        )
        data = kinematics(self.mjx_model, self._mocap(self.make_data(jnp.asarray(X.READY, jnp.float32)), info))
        return self._finish_reset(data, info, params)

    def _finish_reset(self, data: mjx.Data, info: dict, params: PandaParams) -> State:
        """The reset state around `data` (kinematics done) and `info` (the scene)."""
        s = self._sense(data, info)
        info.update(d_min=s["d_min"], d_target=s["d_target"])
        zero = jnp.zeros(())
        metrics = {k: zero for k in ("success", "collision", "colliding", "r_t", "r_o", "r_s", "table")}
        metrics.update(d_min=s["d_min"], d_target=s["d_target"])
        return State(data=data, obs=self._observe(data, info, s), reward=zero, done=zero, metrics=metrics,
                     info=info, params=params)

    def carry_over(self, old: State, new: State) -> State:
        """The fresh episode `new` with the obstacle (position, path, speed, key) of the ending
        episode `old`: the obstacle is not reset between episodes (module docstring)."""
        fixed = new.params.scenario > 0.5  # a fixed scenario restarts its obstacle path instead
        keep = ("obstacle", "waypoint", "obstacle_speed", "obstacle_key")
        info = dict(new.info, **{k: jnp.where(fixed, new.info[k], old.info[k]) for k in keep})
        info["target"] = self._pick_target(info["target_draws"], info["obstacle"], new.params, info["blocked"],
                                           info["beside"])
        data = kinematics(self.mjx_model, self._mocap(new.data, info))  # the moved mocap bodies too
        state = self._finish_reset(data, info, new.params)
        return state.replace(metrics=new.metrics)

    def _step(self, state: State, action: jax.Array) -> State:
        cfg = self.config
        info = self._move_obstacle(dict(state.info), state.params)
        q = state.data.qpos
        ctrl = jnp.clip(jnp.clip(action, -1.0, 1.0) * self._vmax, (self._q_lo - q) / self.dt, (self._q_hi - q) / self.dt)
        # state.data's kinematics are those of its qpos (this step's last line, or the reset's): reused
        data = self.physics_step(self._mocap(state.data, info), ctrl, kinematics_done=True)
        data = kinematics(self.mjx_model, data)  # sense at the new joint angles, not the substep's start
        s = self._sense(data, info)
        colliding = jnp.maximum((s["d_min"] < cfg.tau_o).astype(jnp.float32), s["table"])
        reached = (s["d_target"] < cfg.tau_s).astype(jnp.float32)
        good = reached * (1.0 - colliding)
        penalised = colliding
        if cfg.reward_margin > 0:  # static: the seed's reward has none
            penalised = jnp.maximum((s["d_min"] < cfg.tau_o + cfg.reward_margin).astype(jnp.float32), s["table"])
        r_t = -s["d_target"]
        r_o = -cfg.p_o * penalised if self.task != "reach" else jnp.zeros(())
        r_s = cfg.p_s * reached * (1.0 - penalised)
        streak = (state.info["streak"] + 1.0) * good
        success = (streak >= cfg.success_steps).astype(jnp.float32) * (1.0 - state.info["succeeded"])
        collision = colliding * (1.0 - state.info["collided"])
        info.update(t=state.info["t"] + 1, streak=streak, succeeded=jnp.maximum(state.info["succeeded"], success),
                    collided=jnp.maximum(state.info["collided"], colliding), d_min=s["d_min"],
                    d_target=s["d_target"])
        metrics = dict(success=success, collision=collision, colliding=colliding, r_t=r_t, r_o=r_o, r_s=r_s,
                       d_min=s["d_min"], d_target=s["d_target"], table=s["table"])
        done = success if cfg.end_on_success else jnp.zeros(())
        return state.replace(data=data, obs=self._observe(data, info, s), reward=r_t + r_o + r_s,
                             done=done, metrics=metrics, info=info)


def evaluation_env(env: PandaEnv) -> PandaEnv:
    """`env` as the Panda study tests a controller (Algorithm 4): on its random scenes
    (`blocked_share = beside_share = reward_margin = 0`: those are training knobs) and with episodes that end
    on success (`PandaConfig.end_on_success`). Every Panda evaluation runs on this."""
    cfg = dataclasses.replace(env.config, blocked_share=0.0, beside_share=0.0, reward_margin=0.0, end_on_success=True)
    return PandaEnv(env.task, cfg)
