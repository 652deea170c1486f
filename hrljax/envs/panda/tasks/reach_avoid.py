"""`panda_reach_avoid`: the monolithic controller's env. State 20 (joints, velocities, the
end-effector to the target and to the obstacle); reward terms (the Panda study, eqs. 4.1–4.4):
`r_t` — `R_t = −d_T` [m] (× 1); `r_o` — −1 on a collision (× `p_o`, 4 registered); `r_s` — 1
if `d_T < τ_s` and no collision (× `p_s`, 4 registered)."""

from __future__ import annotations

import jax

from hrljax.envs.base import WorkerSpec
from hrljax.envs.panda.base import PandaBase


class ReachAvoid(PandaBase):
    """Reach the target, avoid the obstacle (module docstring)."""

    task = "reach_avoid"

    @property
    def workers(self) -> tuple[WorkerSpec, ...]:
        """The two sub-controllers (the hybrid's): reaching on `panda_reach` (the first 17
        state entries) and avoiding on `panda_avoid` (all 20); both drive all 7 joints."""
        joints = tuple(range(7))
        return (WorkerSpec("reach", "panda_reach", tuple(range(17)), joints),
                WorkerSpec("avoid", "panda_avoid", tuple(range(20)), joints))

    def reward_scales(self) -> dict[str, float]:
        return {"r_t": 1.0, "r_o": self.config.p_o, "r_s": self.config.p_s}

    def reward_terms(self, s: dict, ev: dict) -> dict[str, jax.Array]:
        return {"r_t": -s["d_target"], "r_o": -ev["penalised"], "r_s": ev["reached"] * (1.0 - ev["penalised"])}
