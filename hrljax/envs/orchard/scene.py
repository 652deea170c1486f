"""The orchard's scene, drawn from the reset key: two rows of trunks, crates beside them, human
workers walking the lane and apples on its ground (`hrljax.envs.orchard.orchard`'s docstring).
`draw` gives the full task's scene; a task file rearranges it (parks what it does not use,
moves the platform's start) before `finish` fixes the dtypes."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from hrljax.envs.orchard import build_xml as X
from hrljax.envs.orchard.constants import (
    CRATE_Y,
    LANE_X,
    LANE_Y,
    PARKED,
    ROW_Y,
    START_CLEARANCE,
    TREE_JITTER,
    TREE_X,
    WORK_X_MAX,
    OrchardParams,
)
from hrljax.envs.orchard.sensing import Ids, platform_distances

N_KEYS = 12
"""Keys `draw` splits the layout key into; task files draw their own changes from the same
keys (`Scene.keys`), so a task's scene stays what it was."""


def uniform(key: jax.Array, shape: tuple, lo, hi) -> jax.Array:
    """float32 `shape`: uniform in `[lo, hi)`."""
    return jax.random.uniform(key, shape, minval=lo, maxval=hi)


def parked(n: int, row: float) -> jax.Array:
    """float32 [n, 2]: `n` positions far outside the orchard (`PARKED`), in row `row` [m]."""
    return jnp.stack([PARKED - 3.0 * jnp.arange(n), jnp.full((n,), PARKED - row)], -1)


def draw(key: jax.Array, params: OrchardParams) -> tuple[list, dict, jax.Array]:
    """The full task's scene from `key`: `(keys, layout, base)` — the `N_KEYS` keys it
    was drawn from, the layout (`trees` [trees, 2], `crates` [crates, 2], `crate_yaw`,
    `human_x`, `human_y`, `human_speed`, `human_dir` [humans], `human_lane` [humans, 2],
    `apples` [apples, 2] in order of x; [m], [rad], [m/s]) and the platform's start
    (x, y, yaw) [3]."""
    ks = jax.random.split(key, N_KEYS)
    u = uniform
    rows = jnp.array([[x, s * ROW_Y] for s in (-1, 1) for x in TREE_X], jnp.float32)
    trees = rows + u(ks[0], (X.N_TREES, 2), -TREE_JITTER, TREE_JITTER)
    crates = jnp.stack([u(ks[1], (X.N_CRATES,), 1.0, 7.0),
                        CRATE_Y * jnp.where(jnp.arange(X.N_CRATES) % 2 == 0, -1.0, 1.0)], -1)
    apples = jnp.stack([u(ks[7], (X.N_APPLES,), LANE_X[0], WORK_X_MAX), u(ks[8], (X.N_APPLES,), -LANE_Y, LANE_Y)], -1)
    layout = dict(
        trees=trees, crates=crates, crate_yaw=u(ks[2], (X.N_CRATES,), -0.3, 0.3),
        human_x=u(ks[3], (X.N_HUMANS,), 2.0, WORK_X_MAX), human_y=u(ks[4], (X.N_HUMANS,), -1.0, 1.0),
        human_speed=u(ks[5], (X.N_HUMANS,), params.human_speed_min, params.human_speed_max),
        human_dir=jnp.where(jax.random.bernoulli(ks[6], 0.5, (X.N_HUMANS,)), 1.0, -1.0),
        human_lane=jnp.array(LANE_X, jnp.float32) * jnp.ones((X.N_HUMANS, 2)),
        apples=apples[jnp.argsort(apples[:, 0])])
    base = jnp.array([0.0, 0.0, 0.0]) + u(ks[9], (3,), -1.0, 1.0) * jnp.array([0.0, 0.0, 0.2])
    return ks, layout, base


def finish(layout: dict, base: jax.Array) -> tuple[dict, jax.Array]:
    """`(layout, base)` as strong float32 (`human_speed` [humans])."""
    layout = dict(layout, human_speed=layout["human_speed"] * jnp.ones(X.N_HUMANS))
    # strong float32 everywhere: a weakly typed leaf (jnp.full of a Python float) turns strong
    # after the first auto-reset and would make jit trace the step a second time
    return {k: jnp.asarray(v).astype(jnp.float32) for k, v in layout.items()}, base.astype(jnp.float32)


def start_in_the_end(ks: list) -> jax.Array:
    """float32 [3]: the base workers' platform start: x ∈ [0, 1], |y| ≤ 0.8 [m] at the lane's
    lower end, any heading [rad]."""
    return jnp.concatenate([uniform(ks[9], (1,), 0.0, 1.0), uniform(ks[10], (1,), -0.8, 0.8),
                            uniform(ks[11], (1,), -math.pi, math.pi)])


def clear_start(key: jax.Array, layout: dict, tries: int = 16) -> jax.Array:
    """float32 [3]: a platform pose (x, y, yaw) in the lane (`avoid_start="lane"`): the first
    of `tries` uniform draws whose platform is at least `START_CLEARANCE` from every
    trunk, human and crate of `layout`, else the clearest draw."""
    kx, ky, kyaw = jax.random.split(key, 3)
    xy = jnp.stack([jax.random.uniform(kx, (tries,), minval=LANE_X[0], maxval=WORK_X_MAX),
                    jax.random.uniform(ky, (tries,), minval=-1.0, maxval=1.0)], -1)   # [tries, 2]
    humans = jnp.stack([layout["human_x"], layout["human_y"]], -1)
    caps = jnp.concatenate([layout["trees"], humans], 0)
    d = jax.vmap(lambda p: jnp.min(platform_distances(p, caps, layout["crates"], layout["crate_yaw"])))(xy)
    ok = d >= START_CLEARANCE
    i = jnp.where(jnp.any(ok), jnp.argmax(ok), jnp.argmax(d))
    yaw = jax.random.uniform(kyaw, (), minval=-math.pi, maxval=math.pi)
    return jnp.concatenate([xy[i], yaw[None]])


def park_humans(layout: dict, row: float) -> dict:
    """`layout` with every human standing still far away (`parked`, in row `row`)."""
    return dict(layout, human_x=parked(X.N_HUMANS, row)[:, 0], human_y=jnp.full((X.N_HUMANS,), PARKED - row),
                human_speed=0.0 * layout["human_speed"])


def set_mocap(ids: Ids, data, info: dict):
    """`data.mocap_pos` / `mocap_quat` for the obstacles, humans and (unpicked) apples of the
    scene `info`."""
    z = lambda n, h: jnp.full((n, 1), h)  # noqa: E731
    pos = data.mocap_pos
    pos = pos.at[ids.m_tree].set(jnp.concatenate([info["trees"], z(X.N_TREES, 0.0)], -1))
    humans = jnp.stack([info["human_x"], info["human_y"]], -1)
    pos = pos.at[ids.m_human].set(jnp.concatenate([humans, z(X.N_HUMANS, 0.0)], -1))
    pos = pos.at[ids.m_crate].set(jnp.concatenate([info["crates"], z(X.N_CRATES, X.CRATE_HALF[2])], -1))
    apple_z = jnp.where(info["picked"] > 0, -1.0, X.APPLE_RADIUS)[:, None]
    pos = pos.at[ids.m_apple].set(jnp.concatenate([info["apples"], apple_z], -1))
    half = info["crate_yaw"] / 2
    quat = data.mocap_quat.at[ids.m_crate].set(
        jnp.stack([jnp.cos(half), 0 * half, 0 * half, jnp.sin(half)], -1))
    return data.replace(mocap_pos=pos, mocap_quat=quat)
