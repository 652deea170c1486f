"""PointMaze, PointPush and PointFall (the HRL adversarial study §3.2, docs/studies/hrl.md) simulated by MJX.

The point is a sphere on two slide joints; its heading θ is kinematic state in
`info["heading"]` (a frictionless sphere's rotation meets no force, so a yaw joint would add a
DOF — 35 % of MJX's step time — and no physics). One control step with action `a ∈ [−1, 1]²`:

1. turn: `θ ← (θ + a₁·π/4) mod 2π` (the spec turns before it moves);
2. move: the drives command the velocity `(a₀ / s) / dt` along the new heading — the point's
   velocity is set to it and two velocity servos hold it for the `n_frames` substeps — so in
   free space the point travels exactly `a₀ / s` (at most `1/s`). Walls, the block and the
   chasm barrier stop it through MuJoCo contacts; the servos push the block physically.

Deliberate difference from the public (non-physical) code, which rejects a whole step that
would collide: here contact removes only the blocked component, so the point slides along a
wall, and the block moves as far as it is pushed.

PointFall's chasm: a pit the point must not enter while it is empty, modelled as a barrier geom
that only the point collides with. The block passes through it; once the block has travelled
`FILL_TRAVEL` of its one-cell run into the pit, it drops into the pit (its `block_z` joint
is set to −1 m, a kinematic event in a planar world that has no gravity) and the barrier is
lowered out of reach (its mocap body to z = −10 m): the filled pit is the bridge.

Reward −0.1 per step, +100 on the step that enters the goal cell (99.9 that step), which ends
the episode (termination). Observation float32 [4]: `(x − x0 [m], y − y0 [m], θ/2π, t/10)`
with `t` the step count (`PointConfig.observe_block` appends the block's displacement).
Time limit 500 steps is the default of the time-limit wrapper.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct

from hrljax.envs.base import Bounds, Hierarchy, State
from hrljax.envs.mjx_env import MjxEnv
from hrljax.envs.point.build_xml import block_limits
from hrljax.envs.point.layouts import Layout

FILL_TRAVEL = 0.9
"""Block travel into the chasm [m of its 1 m run] at which it drops in and bridges it."""
STEP_REWARD = -0.1
"""Reward every step (docs/studies/hrl.md)."""
GOAL_REWARD = 100.0
"""Bonus on the step that enters the goal cell (docs/studies/hrl.md)."""
MAX_TURN = math.pi / 4
"""Largest turn per step [rad] (`a₁ = ±1`)."""


@dataclasses.dataclass(frozen=True)
class PointConfig:
    """Construction-time settings of a Point env (`hrljax.make("point_maze", scale=2.0, ...)`)."""

    scale: float = 4.0
    """Default scale s: the largest step is 1/s m (docs/studies/hrl.md: 4 in training, 1…7 in sweeps)."""
    start_range: float = 0.1
    """Default start range d [m and rad]: x, y, θ each get + U(−d, d) (docs/studies/hrl.md: 0.1 in training)."""
    episode_length: int = 500
    """Time limit [steps] applied by the time-limit wrapper (docs/studies/hrl.md: 500)."""
    n_frames: int = 5
    """Physics substeps per control step (timestep 0.02 s, so dt = 0.1 s by default)."""
    observe_block: bool = False
    """Append the block's displacement from its start [m] on each of its slide axes (PointPush:
    x, y; PointFall: y) to the observation. Not the study's observation, whose 4 variables leave
    a pushed block's place to be inferred from t. Measured (5 seeds, experiments/README.md): HIRO at
    its defaults solves PointPush 5/5 with it (all ≥ 90 at 496k steps) and 0/5 without, so that aliasing is
    what made its seeds learn and collapse. Goals stay on (x, y)."""

    obs_lags: tuple[int, ...] = ()
    """Steps [control steps] back at which the study's observation is repeated after the current one
    (`ObservationHistory`; e.g. `(10, 20)`: the observations at
    the manager's last two decisions for c = 10), so a policy can tell apart, from what it saw,
    states the 4 variables alias (where PointPush's block went). Empty: no history (the study's state).
    Measured on PointPush (5 seeds, experiments/README.md): HIRO with `(5, 10, 20, 40)` and a
    worker frozen at 70 holds ≥ 90 on 4/5 seeds at 1M steps; `(10, 20)` alone lets 4/5 reach 90
    but 1/5 keep it."""

    def __post_init__(self):
        object.__setattr__(self, "obs_lags", tuple(self.obs_lags))
        if any(int(lag) < 1 for lag in self.obs_lags):
            raise ValueError(f"obs_lags must be steps >= 1, got {self.obs_lags!r}")
        if not self.scale > 0:
            raise ValueError(f"scale must be > 0, got {self.scale!r}")
        if not self.start_range >= 0:
            raise ValueError(f"start_range must be >= 0, got {self.start_range!r}")
        if self.episode_length < 1:
            raise ValueError(f"episode_length must be >= 1, got {self.episode_length!r}")
        if self.n_frames < 1:
            raise ValueError(f"n_frames must be >= 1, got {self.n_frames!r}")


@struct.dataclass
class PointParams:
    """Sweepable parameters (pytree leaves: changing them does not recompile)."""

    scale: jax.Array
    """float32 [] — scale s; the largest step is 1/s m."""
    start_range: jax.Array
    """float32 [] — start range d; x, y, θ each get + U(−d, d) at reset."""


class PointEnv(MjxEnv):
    """One of the three Point layouts; see the module docstring for dynamics and rewards."""

    def __init__(self, layout: Layout, config: PointConfig = PointConfig()):
        super().__init__(f"point/{layout.name}.xml", config.n_frames)
        self.layout = layout
        self.config = config
        m = self.mj_model

        def qadr(joint: str) -> int:
            return int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, joint)])

        def dadr(joint: str) -> int:
            return int(m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, joint)])

        self._qx, self._qy = qadr("point_x"), qadr("point_y")
        self._dx, self._dy = dadr("point_x"), dadr("point_y")
        self._chasm = layout.chasm is not None
        if self._chasm:
            self._q_block_y, self._q_block_z = qadr("block_y"), qadr("block_z")
            self._d_block_y = dadr("block_y")
            body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "chasm_barrier")
            self._mocap = int(m.body_mocapid[body])
            self._barrier_lowered = np.array(m.body_pos[body], np.float32) * [1, 1, 0] + [0, 0, -10.0]
        self._q_block = np.array([qadr(f"block_{axis}") for axis in layout.block_axes], np.int32)
        if config.observe_block and not layout.block_axes:
            raise ValueError(f"observe_block=True: layout {layout.name!r} has no movable block to observe")
        observed = layout.block_axes if config.observe_block else ""
        self._block_range = np.array([block_limits(layout)[a] for a in observed], np.float32).reshape(-1, 2)
        """[observed axes, 2]: (low, high) [m] of each observed block displacement (none when off)."""
        self._goal_lo = np.array(layout.goal_cell, np.float32)
        self._start = np.array(layout.start, np.float32)

    # -- declared spaces ---------------------------------------------------------------------

    @property
    def observation_bounds(self) -> Bounds:
        """`(x − x0, y − y0)` per docs/studies/hrl.md, `θ/2π ∈ [0, 1]`, `t/10 ∈ [0, episode_length/10]`;
        with `observe_block`, then the block's slide-joint ranges [m]."""
        lay = self.layout
        return Bounds(
            low=[*lay.obs_xy_low, 0.0, 0.0, *self._block_range[:, 0].tolist()],
            high=[*lay.obs_xy_high, 1.0, self.config.episode_length / 10, *self._block_range[:, 1].tolist()],
        )

    @property
    def action_bounds(self) -> Bounds:
        """`(a₀, a₁) ∈ [−1, 1]²`: step length as a fraction of 1/s, turn as a fraction of π/4."""
        return Bounds(low=[-1.0, -1.0], high=[1.0, 1.0])

    @property
    def hierarchy(self) -> Hierarchy:
        """HIRO's view (docs/studies/hrl.md): goals on (x − x0, y − y0) within `offset ± max` of the layout;
        both levels see the whole observation."""
        lay = self.layout
        low = [o - m for o, m in zip(lay.goal_offset, lay.goal_max)]
        high = [o + m for o, m in zip(lay.goal_offset, lay.goal_max)]
        return Hierarchy(goal_dims=(0, 1), goal_bounds=Bounds(low=low, high=high))

    @property
    def episode_length(self) -> int:
        """Time limit [steps] (docs/studies/hrl.md: 500)."""
        return self.config.episode_length

    def default_params(self) -> PointParams:
        """Scale and start range from the config."""
        return PointParams(
            scale=jnp.float32(self.config.scale), start_range=jnp.float32(self.config.start_range)
        )

    # -- dynamics ----------------------------------------------------------------------------

    def _reset(self, key: jax.Array, params: PointParams) -> State:
        noise = jax.random.uniform(key, (3,), minval=-1.0, maxval=1.0) * params.start_range
        qpos = jnp.asarray(self.mj_model.qpos0, jnp.float32)
        qpos = qpos.at[self._qx].set(noise[0]).at[self._qy].set(noise[1])
        data = self.make_data(qpos)
        info = {"t": jnp.zeros((), jnp.int32), "heading": jnp.mod(self._start[2] + noise[2], 2 * jnp.pi)}
        if self._chasm:
            info["filled"] = jnp.zeros(())
        zero = jnp.zeros(())
        return State(
            data=data,
            obs=self._obs(data, info),
            reward=zero,
            done=zero,
            metrics={"goal": zero, "block_travel": zero},
            info=info,
            params=params,
        )

    def _step(self, state: State, action: jax.Array) -> State:
        a = jnp.clip(action, -1.0, 1.0)
        data = state.data
        theta = jnp.mod(state.info["heading"] + a[1] * MAX_TURN, 2 * jnp.pi)
        speed = a[0] / state.params.scale / self.dt
        vel = speed * jnp.stack([jnp.cos(theta), jnp.sin(theta)])
        qvel = data.qvel.at[self._dx].set(vel[0]).at[self._dy].set(vel[1])
        data = self.physics_step(data.replace(qvel=qvel), vel)
        info = dict(state.info, t=state.info["t"] + 1, heading=theta)
        if self._chasm:
            data, info["filled"] = self._fill_chasm(data, state.info["filled"])
        xy = self._start[:2] + data.qpos[jnp.array([self._qx, self._qy])]
        in_goal = jnp.all((xy >= self._goal_lo) & (xy < self._goal_lo + 1.0)).astype(jnp.float32)
        return state.replace(
            data=data,
            obs=self._obs(data, info),
            reward=STEP_REWARD + GOAL_REWARD * in_goal,
            done=in_goal,
            metrics={"goal": in_goal, "block_travel": self._block_travel(data)},
            info=info,
        )

    def _fill_chasm(self, data, filled: jax.Array):
        """PointFall: drop the block into the pit and lower the barrier once it has travelled far enough."""
        filled = jnp.maximum(filled, (data.qpos[self._q_block_y] >= FILL_TRAVEL).astype(jnp.float32))
        qpos = data.qpos.at[self._q_block_z].set(jnp.where(filled > 0, -1.0, data.qpos[self._q_block_z]))
        qvel = data.qvel.at[self._d_block_y].multiply(1.0 - filled)
        mocap_pos = data.mocap_pos.at[self._mocap].set(
            jnp.where(filled > 0, self._barrier_lowered, data.mocap_pos[self._mocap])
        )
        return data.replace(qpos=qpos, qvel=qvel, mocap_pos=mocap_pos), filled

    def _block_travel(self, data) -> jax.Array:
        """float32 [] — distance [m] the block has slid from its start (0 without a block)."""
        return jnp.sqrt(jnp.sum(data.qpos[self._q_block] ** 2))

    def _obs(self, data, info) -> jax.Array:
        q = data.qpos
        obs = jnp.stack([q[self._qx], q[self._qy], info["heading"] / (2 * jnp.pi), info["t"] / 10.0])
        if self.config.observe_block:
            lo, hi = self._block_range.T
            obs = jnp.concatenate([obs, jnp.clip(q[self._q_block], lo, hi)])  # a joint limit is soft
        return obs.astype(jnp.float32)
