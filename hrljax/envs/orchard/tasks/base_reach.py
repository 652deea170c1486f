"""`orchard_base_reach` (worker W3): drive the platform to within `base_reach` of the apple
among the trunks and crates (no humans), the arm held still. Observation: the base-reach block
[39:45]; action: forward speed and turn rate. Reward terms: `distance` — `−d_goal /
ORCHARD_NORM` (× 1); `arrival` — 1 on arriving, which ends the episode (× 1)."""

from __future__ import annotations

import jax

from hrljax.envs.base import State
from hrljax.envs.orchard import scene
from hrljax.envs.orchard.base import OrchardBase
from hrljax.envs.orchard.constants import ORCHARD_NORM


class BaseReach(OrchardBase):
    """Worker W3's training env (module docstring)."""

    task = "base_reach"

    def arrange(self, ks, layout, base, params):
        """The humans parked; the platform starts at the lane's lower end (`scene.start_in_the_end`)."""
        return scene.park_humans(layout, 0), scene.start_in_the_end(ks)

    def reward_scales(self) -> dict[str, float]:
        return {"distance": 1.0, "arrival": 1.0}

    def reward_terms(self, state: State, s: dict, ev: dict) -> dict[str, jax.Array]:
        return {"distance": -s["d_goal"] / ORCHARD_NORM, "arrival": ev["arrived"]}

    def picked(self, ev: dict) -> jax.Array:
        return ev["arrived"]

    def terminate(self, info: dict, ev: dict) -> jax.Array:
        """Arriving near the apple."""
        return ev["arrived"]
