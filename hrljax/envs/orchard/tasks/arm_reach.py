"""`orchard_arm_reach` (worker W1): move the end-effector to the apple, the platform held still
in an empty orchard. Observation: the arm-reach block [0:17]; action: the six joints. Reward
terms: `distance` — `−d_ee / ARM_NORM` (× 1); `reach` — 1 on touching the apple, which ends the
episode (× 1)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from hrljax.envs.base import State
from hrljax.envs.orchard import build_xml as X
from hrljax.envs.orchard import scene
from hrljax.envs.orchard.base import OrchardBase
from hrljax.envs.orchard.constants import ARM_NORM


def empty_orchard(layout: dict) -> dict:
    """`layout` with every trunk, crate, human and apple parked far away (the arm workers'
    orchard)."""
    layout = dict(layout, trees=scene.parked(X.N_TREES, 0), crates=scene.parked(X.N_CRATES, 3),
                  apples=scene.parked(X.N_APPLES, 6))
    return scene.park_humans(layout, 9)


class ArmReach(OrchardBase):
    """Worker W1's training env (module docstring)."""

    task = "arm_reach"

    def arrange(self, ks, layout, base, params):
        """The apple within the arm's reach (0.5–0.95 m from the mount), nothing else."""
        r, phi = scene.uniform(ks[7], (), 0.5, 0.95), scene.uniform(ks[8], (), -math.pi, math.pi)
        layout = empty_orchard(layout)
        apple = jnp.array(X.ARM_MOUNT) + r * jnp.stack([jnp.cos(phi), jnp.sin(phi)])
        return dict(layout, apples=layout["apples"].at[0].set(apple)), jnp.zeros(3)

    def reward_scales(self) -> dict[str, float]:
        return {"distance": 1.0, "reach": 1.0}

    def reward_terms(self, state: State, s: dict, ev: dict) -> dict[str, jax.Array]:
        return {"distance": -s["d_ee"] / ARM_NORM, "reach": ev["touch_goal"]}

    def picked(self, ev: dict) -> jax.Array:
        return ev["touch_goal"]

    def terminate(self, info: dict, ev: dict) -> jax.Array:
        """Touching the apple."""
        return ev["touch_goal"]
