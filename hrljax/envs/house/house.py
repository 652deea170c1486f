"""`house_nav`: a TurtleBot3 Waffle-class differential-drive robot navigating the house.

The navigation study ("Mobile robot navigation: A study on various DRL and traditional path
planning algorithms", 2023) drives a TurtleBot3 Waffle (360-ray lidar, 0.12–3.5 m) in a Gazebo
house. Here (floor plan: `layout`; MJCF: `build_xml`):

* **Action** float32 [2]: `(v [m/s], ω [rad/s])` in `[−0.26, 0.26] × [−1.82, 1.82]` (the
  Waffle's limits). The wheel speeds `(v ∓ ω·b/2)/r` (b = 0.287 m, r = 0.033 m) are clipped to
  what 0.26 m/s allows, then the change from the current velocity to the acceleration limits
  `ACC_LIMITS` × dt (so the dynamic window a DWA plans in is the one the robot obeys).
  The robot then moves for dt = 0.25 s at that velocity along the chord of its arc (heading
  at mid-step). This is what `mjx.step` of the MJCF gives (contacts off; the velocity servos
  hold the set velocity exactly, so Euler's `qpos + dt·qvel`), but `MjxEnv.physics_step` on
  this model runs MJX's kinematics over the 360 lidar sites and 18 mocap bodies every step, which
  costs far more than the whole analytic scan; so the env writes the same Euler update into `mjx.Data` itself, keeping the
  MJCF's joints, servos and mocap bodies for rendering and the C library's rangefinders.
* **Collision**: the robot's disc of radius `ROBOT_RADIUS` (the Waffle base's circumscribed
  circle) against the obstacle boxes and walker discs, analytically (`geometry`). A
  collision ends the episode (termination, `metrics["collision"] = 1`).
* **Lidar**: 360 rays, 0.12–3.5 m, by the analytic cast of `geometry`.
* **Worlds** (`HouseParams`, pytree leaves: switching worlds never recompiles): furniture
  shifted by up to `furniture_shift` m from the mapped places, each door shut with
  probability `door_shut`, walkers on or off — all drawn from the reset key.
* **Observation** float32 [n_beams + 5]: the scan's minimum over each of `n_beams` equal
  sectors ÷ 3.5 m (sector 0 centred straight ahead), the goal's distance ÷ 10 m, the cosine and
  sine of its bearing in the robot frame, `v / 0.26` and `ω / 1.82`. With `observe_full`
  (what the map-based stack reads, `hrljax.nav.dwa`) it is followed by the pose
  `(x [m], y [m], θ [rad])`, the goal `(x, y)` [m] and the full 360-ray scan ÷ 3.5 m:
  [n_beams + 10 + 360]; see `FULL_POSE` and friends.
* **Reward**: 10 × the decrease of the goal distance [m] per step, +10 on reaching the goal
  (within `goal_radius`), −10 on a collision, −0.01 per step.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from hrljax.envs.base import Bounds, State
from hrljax.envs.house import build_xml as X
from hrljax.envs.house import geometry
from hrljax.envs.house import layout as L
from hrljax.envs.mjx_env import MjxEnv
from hrljax.validation import validate

V_MAX = 0.26
"""Waffle top linear speed [m/s]."""
W_MAX = 1.82
"""Waffle top angular speed [rad/s]."""
ACC_LIMITS = (2.5, 3.2)
"""Linear [m/s²] and angular [rad/s²] acceleration limits (TurtleBot3's DWA settings for the
Waffle, `acc_lim_x` and `acc_lim_theta`)."""
ROBOT_RADIUS = 0.21
"""Collision radius [m]: the circle around the 0.281 × 0.306 m base (0.208 m), rounded up."""
RANGE_MIN = 0.12
"""Lidar minimum range [m]."""
FULL_POSE = 0
"""Offset, after the compact observation, of `(x, y, θ)` in the `observe_full` extension."""
FULL_GOAL = 3
"""Offset of the goal `(x, y)` in the extension."""
FULL_SCAN = 5
"""Offset of the 360 ranges ÷ 3.5 m in the extension."""


@dataclasses.dataclass(frozen=True)
class HouseConfig:
    """Construction-time settings of `house_nav` (`hrljax.make("house_nav", n_beams=24)`)."""

    n_beams: int = 24
    """Lidar sectors in the compact observation (divides 360)."""
    episode_length: int = 400
    """Time limit [control steps] (100 s at dt = 0.25 s)."""
    n_frames: int = 1
    """Physics steps per control step (timestep 0.25 s, so dt = 0.25 s)."""
    physics: str = "default"
    """Physics backend: `mjx`, `c` (the MuJoCo C library through a callback), `auto` (C on a CPU,
    MJX on GPU/TPU) or `default` (the `HRLJAX_PHYSICS` environment variable, else `mjx`); see
    docs/backends.md."""
    goal_radius: float = 0.25
    """Distance to the goal [m] that counts as reaching it."""
    min_goal_distance: float = 1.0
    """Smallest straight-line start–goal distance [m] a reset draws."""
    max_goal_distance: float = 12.0
    """Largest straight-line start–goal distance [m] a reset draws."""
    furniture_shift: float = 0.0
    """Default world: largest furniture displacement [m] per axis from the mapped place."""
    door_shut: float = 0.0
    """Default world: probability that each door is shut."""
    walkers: bool = False
    """Default world: people walk their routes (`layout.WALKER_ROUTES`)."""
    observe_full: bool = False
    """Append pose, goal and the full scan to the observation (for the map-based stack)."""

    def __post_init__(self):
        validate(self)  # types, finiteness and each field's range (hrljax.validation)
        if self.n_beams < 1 or X.N_RAYS % self.n_beams:
            raise ValueError(f"n_beams must divide {X.N_RAYS}, got {self.n_beams!r}")
        for name in ("episode_length", "n_frames"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)!r}")
        if not 0 < self.goal_radius < 2:
            raise ValueError(f"goal_radius must be in (0, 2) m, got {self.goal_radius!r}")
        if not 0 <= self.min_goal_distance < self.max_goal_distance:
            raise ValueError(f"need 0 <= min_goal_distance < max_goal_distance, got "
                             f"{self.min_goal_distance!r}, {self.max_goal_distance!r}")
        if not 0 <= self.door_shut <= 1:
            raise ValueError(f"door_shut must be a probability in [0, 1], got {self.door_shut!r}")
        if not 0 <= self.furniture_shift <= 1.5:
            raise ValueError(f"furniture_shift must be in [0, 1.5] m, got {self.furniture_shift!r}")


@struct.dataclass
class HouseParams:
    """The world a reset draws (pytree leaves)."""

    furniture_shift: jax.Array
    """float32 [] — largest furniture displacement [m] per axis."""
    door_shut: jax.Array
    """float32 [] — probability that each door is shut."""
    walkers: jax.Array
    """float32 [] — 1: people walk; 0: none."""


def start_candidates(spacing: float = 0.25, margin: float = 0.1) -> np.ndarray:
    """float32 [N, 2] lattice points [m] at least `ROBOT_RADIUS + margin` from every wall and
    piece of furniture at its mapped place (where resets draw starts and goals)."""
    xs = np.arange(spacing, L.WIDTH, spacing)
    ys = np.arange(spacing, L.HEIGHT, spacing)
    pts = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2).astype(np.float32)
    boxes = jnp.asarray(np.concatenate([L.wall_boxes(), L.FURNITURE]))
    clear = jax.vmap(lambda p: geometry.clearance(p, boxes, jnp.zeros((0, 3))))(jnp.asarray(pts))
    return pts[np.asarray(clear) >= ROBOT_RADIUS + margin]


class HouseNavEnv(MjxEnv):
    """Point-to-point navigation in the house; see the module docstring."""

    def __init__(self, config: HouseConfig = HouseConfig()):
        super().__init__("house/house.xml", config.n_frames, config.physics)
        self.config = config
        # The MJX model skips the 360 rangefinders (the analytic cast replaces them); the C
        # model keeps them.
        self.mj_model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
        self.mjx_model = mjx.put_model(self.mj_model)
        self._data_template = mjx.make_data(self.mjx_model)
        self.mj_model.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
        m = self.mj_model
        self._q = np.array([m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)]
                            for j in ("robot_x", "robot_y", "robot_yaw")])
        self._origin = np.array(m.body_pos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "robot")][:2], np.float32)

        def mocap(name):
            return int(m.body_mocapid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)])

        self._m_furn = np.array([mocap(f"furniture{i}") for i in range(len(L.FURNITURE))])
        self._m_door = np.array([mocap(f"door{i}") for i in range(len(L.DOORS))])
        self._m_walk = np.array([mocap(f"walker{i}") for i in range(len(L.WALKER_ROUTES))])
        self._m_goal = mocap("goal")
        self.walls = L.wall_boxes()
        self.candidates = start_candidates()

    # -- declared spaces ----------------------------------------------------------------------

    @property
    def observation_bounds(self) -> Bounds:
        """See the module docstring."""
        n = self.config.n_beams
        low, high = [0.0] * n + [0.0, -1, -1, -1, -1], [1.0] * n + [2.0, 1, 1, 1, 1]
        if self.config.observe_full:
            low += [0.0, 0.0, -np.pi, 0.0, 0.0] + [0.0] * X.N_RAYS
            high += [L.WIDTH, L.HEIGHT, np.pi, L.WIDTH, L.HEIGHT] + [1.0] * X.N_RAYS
        return Bounds(low=low, high=high)

    @property
    def action_bounds(self) -> Bounds:
        """`(v, ω)` within the Waffle's limits."""
        return Bounds(low=[-V_MAX, -W_MAX], high=[V_MAX, W_MAX])

    @property
    def episode_length(self) -> int:
        """Time limit [steps]."""
        return self.config.episode_length

    @property
    def episode_metrics(self) -> tuple[str, ...]:
        """Goals reached, collisions and distance travelled [m] per episode."""
        return ("goal", "collision", "travel")

    def default_params(self) -> HouseParams:
        """The world of the config (default: the mapped static house)."""
        c = self.config
        return HouseParams(furniture_shift=jnp.float32(c.furniture_shift), door_shut=jnp.float32(c.door_shut),
                           walkers=jnp.float32(c.walkers))

    # -- the world ----------------------------------------------------------------------------

    def world(self, key: jax.Array, params: HouseParams) -> dict:
        """The obstacles a reset draws: `boxes` [K, 4] (walls, doors — open ones far away —
        and furniture) and the walkers' `phase` [P] ∈ [0, 2) and `active` []."""
        k_f, k_d, k_w = jax.random.split(key, 3)
        shift = jax.random.uniform(k_f, (len(L.FURNITURE), 2), minval=-1, maxval=1) * params.furniture_shift
        furn = jnp.asarray(L.FURNITURE).at[:, :2].add(shift)
        shut = jax.random.uniform(k_d, (len(L.DOORS),)) < params.door_shut
        doors = jnp.asarray(L.door_boxes())
        doors = doors.at[:, :2].set(jnp.where(shut[:, None], doors[:, :2], -100.0))
        boxes = jnp.concatenate([jnp.asarray(self.walls), doors, furn])
        return {"boxes": boxes, "phase": jax.random.uniform(k_w, (len(L.WALKER_ROUTES),), maxval=2.0),
                "walkers_on": params.walkers}

    def walkers(self, info: dict) -> jax.Array:
        """float32 [P, 3] walker discs (x, y, r) at the step count `info["t"]` (far away when off)."""
        dist = jnp.linalg.norm(L.WALKER_ROUTES[:, 1] - L.WALKER_ROUTES[:, 0], axis=-1)
        s = jnp.mod(info["phase"] + info["t"] * self.dt * L.WALKER_SPEED / dist, 2.0)
        frac = jnp.where(s < 1, s, 2 - s)[:, None]
        xy = L.WALKER_ROUTES[:, 0] + frac * (L.WALKER_ROUTES[:, 1] - L.WALKER_ROUTES[:, 0])
        xy = jnp.where(info["walkers_on"] > 0, xy, -100.0)
        return jnp.concatenate([xy, jnp.full((xy.shape[0], 1), L.WALKER_RADIUS)], -1)

    def pose(self, data: mjx.Data) -> jax.Array:
        """float32 [3] robot pose (x [m], y [m], θ [rad] in (−π, π])."""
        q = data.qpos[self._q]
        return jnp.stack([q[0] + self._origin[0], q[1] + self._origin[1], jnp.arctan2(jnp.sin(q[2]), jnp.cos(q[2]))])

    def scan(self, pose: jax.Array, info: dict) -> jax.Array:
        """float32 [360] lidar ranges [m] at `pose`."""
        return geometry.scan(pose, info["boxes"], self.walkers(info), X.N_RAYS, RANGE_MIN, X.RANGE_MAX)

    def _draw_pair(self, key: jax.Array, info: dict) -> tuple[jax.Array, jax.Array]:
        """A start and a goal [2] from the candidates, clear of this world's obstacles, the goal
        within the config's distance range (the first of 64 draws that qualifies)."""
        k1, k2 = jax.random.split(key)
        cand = jnp.asarray(self.candidates)
        walkers = self.walkers(info)
        pts = cand[jax.random.randint(k1, (64, 2), 0, cand.shape[0])]          # [64, 2 (start, goal), 2]
        clear = jax.vmap(jax.vmap(lambda p: geometry.clearance(p, info["boxes"], walkers)))(pts)
        d = jnp.linalg.norm(pts[:, 0] - pts[:, 1], axis=-1)
        ok = jnp.all(clear > ROBOT_RADIUS + 0.05, -1) & (d >= self.config.min_goal_distance) & (d <= self.config.max_goal_distance)
        i = jnp.argmax(ok)
        return pts[i, 0], pts[i, 1]

    # -- dynamics -----------------------------------------------------------------------------

    def _reset(self, key: jax.Array, params: HouseParams) -> State:
        k_world, k_pair, k_yaw = jax.random.split(key, 3)
        info = {**self.world(k_world, params), "t": jnp.zeros((), jnp.int32)}
        start, goal = self._draw_pair(k_pair, info)
        yaw = jax.random.uniform(k_yaw, (), minval=-jnp.pi, maxval=jnp.pi)
        qpos = jnp.zeros(self.mj_model.nq).at[self._q].set(jnp.stack([*(start - self._origin), yaw]))
        info.update(goal=goal, vel=jnp.zeros(2), start=start)
        data = self.make_data(qpos, mocap_pos=self._mocap(info))
        zero = jnp.zeros(())
        return State(data=data, obs=self._obs(self.pose(data), info), reward=zero, done=zero,
                     metrics={"goal": zero, "collision": zero, "travel": zero}, info=info, params=params)

    def _mocap(self, info: dict) -> jax.Array:
        pos = jnp.asarray(self._data_template.mocap_pos)
        b = info["boxes"]
        nw, nd = len(self.walls), len(L.DOORS)
        pos = pos.at[self._m_door, :2].set(b[nw:nw + nd, :2]).at[self._m_door, 2].set(
            jnp.where(b[nw:nw + nd, 0] > -50, L.WALL_HEIGHT / 2, -5.0))
        pos = pos.at[self._m_furn, :2].set(b[nw + nd:, :2])
        w = self.walkers(info)
        pos = pos.at[self._m_walk, :2].set(w[:, :2]).at[self._m_walk, 2].set(jnp.where(w[:, 0] > -50, 0.8, -5.0))
        return pos.at[self._m_goal].set(jnp.stack([info["goal"][0], info["goal"][1], 0.01]))

    def command(self, vel: jax.Array, action: jax.Array) -> jax.Array:
        """float32 [2] the `(v, ω)` the robot runs this step: `action` within the wheel-speed
        and acceleration limits (module docstring) from the current `vel` [2]."""
        a = jnp.clip(action, jnp.array([-V_MAX, -W_MAX]), jnp.array([V_MAX, W_MAX]))
        half = X.WHEEL_SEPARATION / 2
        wheels = jnp.clip(jnp.stack([a[0] - a[1] * half, a[0] + a[1] * half]), -V_MAX, V_MAX)
        a = jnp.stack([(wheels[0] + wheels[1]) / 2, (wheels[1] - wheels[0]) / (2 * half)])
        step = jnp.array(ACC_LIMITS) * self.dt
        return jnp.clip(a, vel - step, vel + step)

    def _step(self, state: State, action: jax.Array) -> State:
        info = state.info
        pose = self.pose(state.data)
        vel = self.command(info["vel"], action)
        mid = pose[2] + vel[1] * self.dt / 2
        qvel = jnp.zeros(self.mj_model.nv).at[self._q].set(jnp.stack([vel[0] * jnp.cos(mid), vel[0] * jnp.sin(mid), vel[1]]))
        info = {**info, "t": info["t"] + 1, "vel": vel}
        # What mjx.step computes here (contacts off, the servos holding qvel exactly): Euler's
        # qpos + dt·qvel; integrated directly (see the module docstring for why).
        data = state.data.replace(qpos=state.data.qpos + self.dt * qvel, qvel=qvel, ctrl=qvel[self._q],
                                  mocap_pos=self._mocap(info))
        new_pose = self.pose(data)
        hit = geometry.clearance(new_pose[:2], info["boxes"], self.walkers(info)) < ROBOT_RADIUS
        d_old = jnp.linalg.norm(info["goal"] - pose[:2])
        d_new = jnp.linalg.norm(info["goal"] - new_pose[:2])
        goal = (d_new <= self.config.goal_radius) & ~hit
        reward = 10.0 * (d_old - d_new) + 10.0 * goal - 10.0 * hit - 0.01
        f = lambda b: b.astype(jnp.float32)  # noqa: E731
        return state.replace(data=data, obs=self._obs(new_pose, info), reward=reward, done=f(goal | hit),
                             metrics={"goal": f(goal), "collision": f(hit),
                                      "travel": jnp.linalg.norm(new_pose[:2] - pose[:2])}, info=info)

    def _obs(self, pose: jax.Array, info: dict) -> jax.Array:
        ranges = self.scan(pose, info)
        n = self.config.n_beams
        width = X.N_RAYS // n
        beams = jnp.min(jnp.roll(ranges, width // 2).reshape(n, width), -1) / X.RANGE_MAX
        rel = info["goal"] - pose[:2]
        bearing = jnp.arctan2(rel[1], rel[0]) - pose[2]
        dist = jnp.minimum(jnp.linalg.norm(rel) / 10.0, 2.0)
        obs = [beams, jnp.stack([dist, jnp.cos(bearing), jnp.sin(bearing), info["vel"][0] / V_MAX, info["vel"][1] / W_MAX])]
        if self.config.observe_full:
            obs += [pose, info["goal"], ranges / X.RANGE_MAX]
        return jnp.concatenate(obs).astype(jnp.float32)
