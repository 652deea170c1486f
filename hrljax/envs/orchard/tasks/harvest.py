"""`orchard`: the full harvesting task (the managers' and the flat baselines' reward).

Drive to the target apple and touch it with the end-effector (it is picked and the next one
becomes the target) until all apples are picked or time runs out. Observation: all 49 state
variables (53 with `observe_humans`); action: all 8. Reward terms (scale from `OrchardConfig`):

* `apple` — 1 per apple picked (× `apple_bonus`);
* `arrival` — 1 the first time the platform arrives near each target apple (× 1);
* `touch` — −1 per step in which anything touches (× `touch_penalty`);
* `progress` — `Φ(s′) − Φ(s)`, `Φ = −(d_ee / ARM_NORM + d_goal / ORCHARD_NORM)` to the same
  apple on both sides (× 1; potential-based shaping);
* `avoid` — `mean_links d_link − 1 + d_nearest − 1` (≤ 0; × `avoid_weight`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from hrljax.envs.base import State, WorkerSpec
from hrljax.envs.orchard import build_xml as X
from hrljax.envs.orchard import sensing as S
from hrljax.envs.orchard.base import OrchardBase
from hrljax.envs.orchard.constants import ARM_NORM, OBS_BLOCKS, ORCHARD_NORM, TASK_ACTIONS, WORKER_ORDER


class Harvest(OrchardBase):
    """The full orchard task (module docstring)."""

    task = "orchard"

    @property
    def workers(self) -> tuple[WorkerSpec, ...]:
        """The four workers W1–W4 (the orchard study), each trained with DDPG on
        `orchard_<task>`, in `WORKER_ORDER`."""
        return tuple(WorkerSpec(task, f"orchard_{task}", tuple(range(*OBS_BLOCKS[task])), TASK_ACTIONS[task])
                     for task in WORKER_ORDER)

    def reward_scales(self) -> dict[str, float]:
        cfg = self.config
        return {"apple": cfg.apple_bonus, "arrival": 1.0, "touch": cfg.touch_penalty, "progress": 1.0,
                "avoid": cfg.avoid_weight}

    def reward_terms(self, state: State, s: dict, ev: dict) -> dict[str, jax.Array]:
        phi_old = -(state.info["d_ee"] / ARM_NORM + state.info["d_goal"] / ORCHARD_NORM)
        phi_new = -(s["d_ee"] / ARM_NORM + s["d_goal"] / ORCHARD_NORM)
        # the arrival bonus is paid once per apple: driving out and back in earns nothing
        # (info["arrived"]: paid for the current target; reset when it is picked)
        return {"apple": ev["touch_goal"], "arrival": ev["arrived"] * (1.0 - state.info["arrived"]),
                "touch": -ev["touching"], "progress": phi_new - phi_old,
                "avoid": jnp.mean(ev["d_links"]) - 1.0 + ev["d_base"] - 1.0}

    def picked(self, ev: dict) -> jax.Array:
        return ev["touch_goal"]

    def advance(self, state: State, data, info: dict, s: dict, ev: dict):
        """Picks the touched apple: it leaves the scene and the next one becomes the target."""
        k, touch_goal = info["target"], ev["touch_goal"]
        info = dict(info, picked=info["picked"].at[k].max(touch_goal),
                    target=jnp.minimum(k + touch_goal.astype(jnp.int32), X.N_APPLES - 1),
                    arrived=jnp.maximum(state.info["arrived"], ev["arrived"]) * (1.0 - touch_goal))
        s = S.aim(s, info["target"], info)
        return self._mocap(data, info), info, s

    def terminate(self, info: dict, ev: dict) -> jax.Array:
        """Every apple picked."""
        return (jnp.sum(info["picked"]) >= X.N_APPLES).astype(jnp.float32)
