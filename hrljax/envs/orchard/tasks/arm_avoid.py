"""`orchard_arm_avoid` (worker W2): keep the arm's links clear of a trunk within reach and a
human walking past, the platform held still. Observation: the arm-avoid block [17:39]; action:
the six joints. Reward terms: `clearance` — `Σ_links d_link` (normalised skin distances, × 1);
`touch` — −1 if any link touches (× 1: the orchard study's −1, not `touch_penalty`)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from hrljax.envs.base import State
from hrljax.envs.orchard import build_xml as X
from hrljax.envs.orchard import scene
from hrljax.envs.orchard.base import OrchardBase
from hrljax.envs.orchard.tasks.arm_reach import empty_orchard


class ArmAvoid(OrchardBase):
    """Worker W2's training env (module docstring)."""

    task = "arm_avoid"

    def arrange(self, ks, layout, base, params):
        """One trunk 0.55–1.1 m from the mount and one human walking past on a short lane
        (x ∈ [−2, 2], 0.65–1 m to one side); nothing else."""
        u = scene.uniform
        r, phi = u(ks[0], (), 0.55, 1.1), u(ks[1], (), -math.pi, math.pi)
        layout = empty_orchard(layout)
        side = jnp.where(jax.random.bernoulli(ks[2], 0.5), 1.0, -1.0)
        trunk = jnp.array(X.ARM_MOUNT) + r * jnp.stack([jnp.cos(phi), jnp.sin(phi)])
        layout.update(trees=layout["trees"].at[0].set(trunk),
                      human_x=layout["human_x"].at[0].set(u(ks[3], (), -2.0, 2.0)),
                      human_y=layout["human_y"].at[0].set(side * u(ks[4], (), 0.65, 1.0)),
                      human_speed=layout["human_speed"].at[0].set(
                          u(ks[5], (), params.human_speed_min, params.human_speed_max)),
                      human_lane=layout["human_lane"].at[0].set(jnp.array([-2.0, 2.0])))
        return layout, jnp.zeros(3)

    def reward_scales(self) -> dict[str, float]:
        return {"clearance": 1.0, "touch": 1.0}

    def reward_terms(self, state: State, s: dict, ev: dict) -> dict[str, jax.Array]:
        return {"clearance": jnp.sum(ev["d_links"]), "touch": -jnp.max(s["link_touch"])}
