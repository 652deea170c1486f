"""`panda_reach`: the reaching sub-controller's env. State 17 (no obstacle vector); reward
terms: `r_t` — `R_t = −d_T` [m] (× 1); `r_s` — 1 if `d_T < τ_s` and no collision (× `p_s`,
4 registered). No `R_o`: `p_o` is unused."""

from __future__ import annotations

import jax

from hrljax.envs.panda.base import PandaBase


class Reach(PandaBase):
    """Reach the target, blind to the obstacle (module docstring)."""

    task = "reach"
    observe_obstacle = False

    def reward_scales(self) -> dict[str, float]:
        return {"r_t": 1.0, "r_s": self.config.p_s}

    def reward_terms(self, s: dict, ev: dict) -> dict[str, jax.Array]:
        return {"r_t": -s["d_target"], "r_s": ev["reached"] * (1.0 - ev["penalised"])}
