"""The orchard robot's senses: model ids, skin distances to the obstacles, and the 49 state
variables (`hrljax.envs.orchard.orchard`'s docstring lists them). Pure functions of the MJX data
and the scene (`State.info`), shared by every orchard task."""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from hrljax.envs import geometry as G
from hrljax.envs.base import Bounds
from hrljax.envs.orchard import build_xml as X
from hrljax.envs.orchard.constants import (
    ARM_NORM,
    CAP_RADIUS,
    CAP_Z,
    HUMAN_OBS,
    HUMAN_SPEED_NORM,
    LINK_RADIUS,
    N_CAPS,
    OBSTACLE_Z,
    ORCHARD_NORM,
    SENSE_ARM,
    SENSE_BASE,
    SENSE_OBSTACLES,
)


class Ids(NamedTuple):
    """Model indices, looked up once when an orchard env is built (`model_ids`)."""

    q_base: np.ndarray
    """int32 [3]: qpos addresses of the platform's x, y [m] and yaw [rad]."""
    dof_base: np.ndarray
    """int32 [2]: qvel addresses of the platform's x and y velocities."""
    q_arm: np.ndarray
    """int32 [6]: qpos addresses of the arm joints j1…j6."""
    links: np.ndarray
    """int32 [6]: body ids of link1…link6."""
    ee: int
    """Site id of the end-effector."""
    m_tree: np.ndarray
    """int32 [trees]: mocap ids of the trunks."""
    m_human: np.ndarray
    """int32 [humans]: mocap ids of the human workers."""
    m_crate: np.ndarray
    """int32 [crates]: mocap ids of the crates."""
    m_apple: np.ndarray
    """int32 [apples]: mocap ids of the apples."""


def model_ids(m: mujoco.MjModel, xml_path) -> Ids:
    """The `Ids` of the orchard model `m` (loaded from `xml_path`, named in the error when a
    body is missing)."""

    def jid(name):
        return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)

    def bid(name):
        return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)

    def mocap(prefix, n):
        return np.array([m.body_mocapid[bid(f"{prefix}{i}")] for i in range(n)], np.int32)

    for name, n in (("tree", X.N_TREES), ("human", X.N_HUMANS), ("crate", X.N_CRATES), ("apple", X.N_APPLES)):
        if any(bid(f"{name}{i}") < 0 for i in range(n)):
            raise ValueError(f"{xml_path}: expected bodies {name}0…{name}{n - 1}; run `make xml`")
    return Ids(q_base=np.array([m.jnt_qposadr[jid(j)] for j in ("base_x", "base_y", "base_yaw")], np.int32),
               dof_base=np.array([m.jnt_dofadr[jid(j)] for j in ("base_x", "base_y")], np.int32),
               q_arm=np.array([m.jnt_qposadr[jid(j)] for j, *_ in X.LINKS], np.int32),
               links=np.array([bid(f"link{i + 1}") for i in range(len(X.LINKS))], np.int32),
               ee=mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ee"),
               m_tree=mocap("tree", X.N_TREES), m_human=mocap("human", X.N_HUMANS),
               m_crate=mocap("crate", X.N_CRATES), m_apple=mocap("apple", X.N_APPLES))


def rot(yaw: jax.Array, v: jax.Array) -> jax.Array:
    """The 2-D vectors `v` [..., 2] rotated by `−yaw` (world → platform frame)."""
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    return jnp.stack([c * v[..., 0] + s * v[..., 1], -s * v[..., 0] + c * v[..., 1]], -1)


def platform_distances(base_xy: jax.Array, cap_xy: jax.Array, crates: jax.Array, crate_yaw: jax.Array) -> jax.Array:
    """float32 [obstacles]: signed distance [m] from the platform's collider at `base_xy` [2]
    to each trunk and human (`cap_xy` [caps, 2], in `CAP_RADIUS`'s order), then each
    crate (`crates` [crates, 2], yaw `crate_yaw` [crates] [rad])."""
    d_caps = jnp.linalg.norm(cap_xy - base_xy, axis=-1) - X.BASE_RADIUS - CAP_RADIUS
    crate_c = jnp.concatenate([crates, jnp.full((X.N_CRATES, 1), X.CRATE_HALF[2])], -1)
    p = jnp.concatenate([jnp.broadcast_to(base_xy, (X.N_CRATES, 2)), crate_c[:, 2:]], -1)
    d_crates = G.point_box_distance(p, crate_c, crate_yaw, jnp.asarray(X.CRATE_HALF)) - X.BASE_RADIUS
    return jnp.concatenate([d_caps, d_crates])


def arm_origins(ids: Ids, data) -> jax.Array:
    """float32 [7, 3]: world origins [m] of link1…link6 and the end-effector (the arm's six
    capsules run between consecutive ones)."""
    return jnp.concatenate([data.xpos[ids.links], data.site_xpos[ids.ee][None]], 0)


def human_clearance(ids: Ids, data, human_xy: jax.Array) -> jax.Array:
    """float32 [humans]: each human's clearance [m] to the robot (platform collider and arm
    links, the robot as in `data`) were they standing at `human_xy` [humans, 2]."""
    base_xy = data.qpos[ids.q_base[:2]]
    platform = jnp.linalg.norm(human_xy - base_xy, axis=-1) - X.BASE_RADIUS - X.HUMAN_RADIUS
    origins = arm_origins(ids, data)
    z = jnp.asarray(CAP_Z[X.N_TREES:])                                                      # [humans, 2]
    bottom = jnp.concatenate([human_xy, z[:, :1]], -1)[None]
    top = jnp.concatenate([human_xy, z[:, 1:]], -1)[None]
    arm = G.segment_segment_distance(origins[:-1, None], origins[1:, None], bottom, top) \
        - LINK_RADIUS[:, None] - X.HUMAN_RADIUS                                            # [6, humans]
    return jnp.minimum(platform, jnp.min(arm, 0))


def _link_distances(origins: jax.Array, cap_xy: jax.Array, info: dict) -> jax.Array:
    """float32 [6, obstacles]: signed distance [m] of each arm link (between `origins` [7, 3])
    to each trunk and human (`cap_xy` [caps, 2]) and crate (`info`)."""
    a, b = origins[:-1, None], origins[1:, None]  # [6, 1, 3]
    bottom = jnp.concatenate([cap_xy, jnp.asarray(CAP_Z[:, :1])], -1)[None]  # [1, caps, 3]
    top = jnp.concatenate([cap_xy, jnp.asarray(CAP_Z[:, 1:])], -1)[None]
    d_caps = G.segment_segment_distance(a, b, bottom, top) - LINK_RADIUS[:, None] - CAP_RADIUS
    crate_c = jnp.concatenate([info["crates"], jnp.full((X.N_CRATES, 1), X.CRATE_HALF[2])], -1)[None]
    d_crates = G.segment_box_distance(a, b, crate_c, info["crate_yaw"][None], jnp.asarray(X.CRATE_HALF)) \
        - LINK_RADIUS[:, None]
    return jnp.concatenate([d_caps, d_crates], 1)


def sense(ids: Ids, data, info: dict, touch_margin: float, observe_humans: bool) -> dict:
    """Every geometric quantity the observation, reward and metrics need: the platform pose
    (`base_xy` [2] [m], `yaw` [rad]), the arm (`origins` [7, 3], `ee` [3] [m]), the skin
    distances [m] (`d_links` [6], `d_base_all` [obstacles], `d_base`) and touching flags
    (`link_touch` [6], `base_touch`, `human_touch`; at or below `touch_margin` [m]), the
    obstacle nearest the platform (`nearest` [2]), all obstacle centres (`obs_xy`), the target
    apple (`apple` [3], `d_ee`, `d_goal` [m]; `aim`) and with `observe_humans` the nearest
    human's `human_rel` and `human_vel` (world frame, [m], [m/s])."""
    q = data.qpos
    base_xy, yaw = q[ids.q_base[:2]], q[ids.q_base[2]]
    humans = jnp.stack([info["human_x"], info["human_y"]], -1)
    cap_xy = jnp.concatenate([info["trees"], humans], 0)
    origins = arm_origins(ids, data)
    d_all = _link_distances(origins, cap_xy, info)
    d_links = jnp.min(d_all, 1)  # [6]
    d_base_all = platform_distances(base_xy, cap_xy, info["crates"], info["crate_yaw"])  # [obstacles]
    d_base_caps = d_base_all[:N_CAPS]
    obs_xy = jnp.concatenate([cap_xy, info["crates"]], 0)
    humans_at = slice(X.N_TREES, X.N_TREES + X.N_HUMANS)
    d_human = jnp.minimum(jnp.min(d_all[:, humans_at]), jnp.min(d_base_caps[humans_at]))
    s = dict(base_xy=base_xy, yaw=yaw, origins=origins, ee=origins[-1],
             d_links=d_links, link_touch=(d_links <= touch_margin).astype(jnp.float32),
             human_touch=(d_human <= touch_margin).astype(jnp.float32),
             d_base_all=d_base_all, d_base=jnp.min(d_base_all),
             base_touch=(jnp.min(d_base_all) <= touch_margin).astype(jnp.float32),
             nearest=obs_xy[jnp.argmin(d_base_all)], obs_xy=obs_xy)
    if observe_humans:
        j = jnp.argmin(jnp.linalg.norm(humans - base_xy, axis=-1))
        v_human = jnp.stack([info["human_dir"][j] * info["human_speed"][j], jnp.zeros(())])
        s.update(human_rel=humans[j] - base_xy, human_vel=v_human - data.qvel[ids.dof_base])
    return aim(s, info["target"], info)


def aim(s: dict, target: jax.Array, info: dict) -> dict:
    """`s` with the target apple's centre and its distances to the end-effector and platform."""
    apple = jnp.concatenate([info["apples"][target], jnp.array([X.APPLE_RADIUS])])
    return dict(s, apple=apple, d_ee=jnp.linalg.norm(apple - s["ee"]),
                d_goal=jnp.linalg.norm(apple[:2] - s["base_xy"]))


def full_observation_bounds(observe_humans: bool) -> Bounds:
    """Bounds of the full task's observation: the 49 state variables (and with
    `observe_humans` the `HUMAN_OBS` more)."""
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
    if observe_humans:
        add(HUMAN_OBS, -1.0, 1.0)
    return Bounds(low=lo, high=hi)


def _arm_blocks(ids: Ids, s: dict, q: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The arm-reach [17] and arm-avoid [22] blocks of the state (unclipped)."""
    yaw = s["yaw"]
    mount_w = s["base_xy"] + rot(-yaw, jnp.asarray(X.ARM_MOUNT))
    mount = jnp.concatenate([mount_w, jnp.array([X.BASE_TOP])])

    def local(p):  # world [..., 3] -> platform frame relative to the arm mount
        d = p - mount
        return jnp.concatenate([rot(yaw, d[..., :2]), d[..., 2:]], -1)

    joints = local(s["origins"][2:6]).reshape(-1) / ARM_NORM
    diff = local(s["apple"]) - local(s["ee"])
    to_apple = s["apple"][:2] - mount_w
    bearing = jnp.arctan2(to_apple[1], to_apple[0]) - yaw - q[ids.q_arm[0]]
    bearing = jnp.arctan2(jnp.sin(bearing), jnp.cos(bearing)) / math.pi
    arm_reach = jnp.concatenate([joints, s["d_ee"][None] / ARM_NORM, diff / ARM_NORM, bearing[None]])
    nearest3 = jnp.argsort(s["d_base_all"])[:3]
    centres = jnp.concatenate([s["obs_xy"][nearest3], jnp.asarray(OBSTACLE_Z)[nearest3, None]], -1)
    arm_avoid = jnp.concatenate([s["d_links"] / SENSE_ARM, jnp.max(s["link_touch"])[None], s["link_touch"],
                                 local(centres).reshape(-1) / SENSE_OBSTACLES])
    return arm_reach, arm_avoid


def observe(ids: Ids, s: dict, q: jax.Array, base_reach: float, observe_humans: bool) -> jax.Array:
    """float32 [49] (53 with `observe_humans`): the full task's observation from the sensed `s`
    and the joint positions `q`, clipped to `full_observation_bounds`; `base_reach` [m] sets
    the "goal touched" flag."""
    yaw = s["yaw"]
    arm_reach, arm_avoid = _arm_blocks(ids, s, q)
    goal_w = s["apple"][:2] - s["base_xy"]
    reached = (s["d_goal"] <= base_reach).astype(jnp.float32)
    base_reach_block = jnp.concatenate([reached[None], s["d_goal"][None] / ORCHARD_NORM, goal_w / ORCHARD_NORM,
                                        rot(yaw, goal_w) / ORCHARD_NORM])
    base_avoid = jnp.concatenate([s["d_base"][None] / SENSE_BASE, s["base_touch"][None],
                                  rot(yaw, s["nearest"] - s["base_xy"]) / SENSE_BASE])
    blocks = [arm_reach, arm_avoid, base_reach_block, base_avoid]
    if observe_humans:
        blocks += [rot(yaw, s["human_rel"]) / SENSE_BASE, rot(yaw, s["human_vel"]) / HUMAN_SPEED_NORM]
    bounds = full_observation_bounds(observe_humans)
    return jnp.clip(jnp.concatenate(blocks), bounds.low, bounds.high).astype(jnp.float32)
