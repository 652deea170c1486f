"""`orchard_base_avoid` (worker W4): keep the platform clear of the trunks, crates and walking
humans (no apples), the arm held still. Observation: the base-avoid block [45:49] (with
`observe_humans` [45:53]: the nearest human too); action: forward speed and turn rate. Reward
terms: `clearance` — `d_nearest` (normalised, × 1); `touch` — −1 if the platform touches (× 1)."""

from __future__ import annotations

import jax

from hrljax.envs.base import State
from hrljax.envs.orchard import build_xml as X
from hrljax.envs.orchard import scene
from hrljax.envs.orchard.base import OrchardBase
from hrljax.envs.orchard.constants import HUMAN_OBS, OBS_BLOCKS, OBS_SIZE


class BaseAvoid(OrchardBase):
    """Worker W4's training env (module docstring)."""

    task = "base_avoid"

    @property
    def _block(self) -> tuple[int, int]:
        """Its `OBS_BLOCKS` entry, and with `observe_humans` the `HUMAN_OBS` variables after
        it (`[45:53]`)."""
        a, b = OBS_BLOCKS[self.task]
        return (a, OBS_SIZE + HUMAN_OBS) if self.config.observe_humans else (a, b)

    def arrange(self, ks, layout, base, params):
        """The apples parked; the platform starts at the lane's lower end (`avoid_start="end"`)
        or in the lane clear of every obstacle (`"lane"`)."""
        if self.config.avoid_start == "lane":
            base = scene.clear_start(ks[9], layout)
        else:
            base = scene.start_in_the_end(ks)
        return dict(layout, apples=scene.parked(X.N_APPLES, 6)), base

    def reward_scales(self) -> dict[str, float]:
        return {"clearance": 1.0, "touch": 1.0}

    def reward_terms(self, state: State, s: dict, ev: dict) -> dict[str, jax.Array]:
        return {"clearance": ev["d_base"], "touch": -s["base_touch"]}
