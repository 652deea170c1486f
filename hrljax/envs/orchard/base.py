"""The orchard's robot base: the platform and arm on the orchard model, shared by every task.

`OrchardBase` holds what the five tasks have in common (`hrljax.envs.orchard.orchard`'s
docstring): the model ids, the action mapping (arm joint velocities, a differential-drive
platform, the idle arm stowed), the walking humans, the reset of the platform, arm and scene,
the senses (`sensing`) and the full observation, of which a worker task sees its block. A task
(`tasks/`) is a thin subclass that sets `task`, rearranges the scene (`arrange`), names its
reward terms (`reward_terms`, each scaled by `reward_scales` from the config) and says when it
ends (`terminate`). The reward is `Σ_k scale_k · term_k`; each scaled term is logged every step
as `reward/<term>` in `State.metrics` (they add up to the reward) and summed per episode in
training logs (`episode_metrics`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from hrljax.envs.base import Bounds, State
from hrljax.envs.mjx_env import MjxEnv, kinematics
from hrljax.envs.orchard import build_xml as X
from hrljax.envs.orchard import scene
from hrljax.envs.orchard import sensing as S
from hrljax.envs.orchard.constants import (
    HOME,
    HUMAN_OBS,
    OBS_BLOCKS,
    OBS_SIZE,
    PICK_DISTANCE,
    SENSE_ARM,
    SENSE_BASE,
    TASK_ACTIONS,
    OrchardParams,
)

STEP_METRICS = ("picked", "apples", "touching", "collision", "human_collision", "base_travel", "arm_path")
"""The metrics every orchard task logs each step besides its reward terms (module docstring of
`hrljax.envs.orchard.orchard`)."""


class OrchardBase(MjxEnv):
    """The platform and arm in the orchard; a task subclass sets `task` and its reward."""

    task: str = ""
    """The task's name in `TASKS` (the registry name is `orchard` or `orchard_<task>`)."""
    unroll_substeps = False
    """Substeps as a rolled loop: measured on 2 cores, unrolling made the batched step 10 % faster
    but doubled its compile time (55 s → 30 s rolled), which every test and run pays."""

    def __init__(self, config):
        """`config`: an `OrchardConfig`."""
        super().__init__(X.XML_PATH, config.n_frames, config.physics)
        self.config = config
        self._ids = ids = S.model_ids(self.mj_model, self.xml_path)
        self._q_base, self._dof_base, self._q_arm, self._links, self._ee = (
            ids.q_base, ids.dof_base, ids.q_arm, ids.links, ids.ee)
        self._m_tree, self._m_human, self._m_crate, self._m_apple = ids.m_tree, ids.m_human, ids.m_crate, ids.m_apple
        self._actions = np.array(TASK_ACTIONS[self.task], np.int32)

    # -- declared spaces ---------------------------------------------------------------------

    def full_observation_bounds(self) -> Bounds:
        """Bounds of the full task's observation: the 49 state variables (and the
        `observe_humans` ones)."""
        return S.full_observation_bounds(self.config.observe_humans)

    @property
    def _block(self) -> tuple[int, int]:
        """`[start, stop)` of this task's observation in the full one (the whole of it for the
        full task, a worker's `OBS_BLOCKS` entry otherwise)."""
        if self.task not in OBS_BLOCKS:
            return 0, OBS_SIZE + (HUMAN_OBS if self.config.observe_humans else 0)
        return OBS_BLOCKS[self.task]

    @property
    def observation_bounds(self) -> Bounds:
        """The full observation's bounds, cut to this task's block."""
        full = self.full_observation_bounds()
        a, b = self._block
        return Bounds(low=full.low[a:b], high=full.high[a:b])

    @property
    def action_bounds(self) -> Bounds:
        """[−1, 1] per driven dimension (`TASK_ACTIONS`)."""
        n = len(TASK_ACTIONS[self.task])
        return Bounds(low=[-1.0] * n, high=[1.0] * n)

    @property
    def episode_length(self) -> int:
        """Time limit [control steps]."""
        return self.config.episode_length

    @property
    def episode_metrics(self) -> tuple[str, ...]:
        """Summed per episode in training logs: `picked` (apples picked, or the reach workers'
        successes), `collision`, `human_collision` and every reward term (`reward/<term>`)."""
        return ("picked", "collision", "human_collision") + tuple(f"reward/{k}" for k in self.reward_scales())

    def default_params(self) -> OrchardParams:
        """Human walking speeds from the config."""
        return OrchardParams(human_speed_min=jnp.float32(self.config.human_speed_min),
                             human_speed_max=jnp.float32(self.config.human_speed_max))

    # -- what a task file decides ------------------------------------------------------------

    def arrange(self, ks: list, layout: dict, base: jax.Array, params: OrchardParams) -> tuple[dict, jax.Array]:
        """The task's scene from the full task's (`scene.draw`: its keys `ks`, `layout`, the
        platform start `base` [3]); the full task keeps it."""
        return layout, base

    def reward_scales(self) -> dict[str, float]:
        """Term name → its scale in the reward (from the config; 1 for a term without a field)."""
        raise NotImplementedError

    def reward_terms(self, state: State, s: dict, ev: dict) -> dict[str, jax.Array]:
        """Term name → float32 [] unscaled value, from the previous `state`, the sensed `s`
        (`sensing.sense`) and the step's events `ev` (`_events`)."""
        raise NotImplementedError

    def terminate(self, info: dict, ev: dict) -> jax.Array:
        """float32 []: 1 when this step ends the episode (after `advance`'s `info`); never by
        default (the time limit ends it)."""
        return jnp.zeros(())

    def picked(self, ev: dict) -> jax.Array:
        """float32 []: the `picked` metric of this step (none by default)."""
        return jnp.zeros(())

    def advance(self, state: State, data, info: dict, s: dict, ev: dict):
        """`(data, info, s)` after the task's own bookkeeping of this step (none by default)."""
        return data, info, s

    # -- sensing -----------------------------------------------------------------------------

    def human_clearance(self, data, human_xy: jax.Array) -> jax.Array:
        """float32 [humans]: each human's clearance [m] to the robot (platform collider and arm
        links, the robot as in `data`) were they standing at `human_xy` [humans, 2]."""
        return S.human_clearance(self._ids, data, human_xy)

    def clearance(self, data, info) -> jax.Array:
        """float32 []: the robot's smallest signed distance [m] to any obstacle (trunks, humans,
        crates; from the platform collider and every arm link), the robot as in `data` and the
        obstacles as in `info` (a state's `info`). At or below `touch_margin` it is touching."""
        s = self._sense(data, info)
        return jnp.minimum(jnp.min(s["d_links"]), s["d_base"])

    def _sense(self, data, info) -> dict:
        """`sensing.sense` under this config."""
        return S.sense(self._ids, data, info, self.config.touch_margin, self.config.observe_humans)

    def _observe(self, s: dict, q: jax.Array) -> jax.Array:
        """This task's block of the full observation."""
        a, b = self._block
        return S.observe(self._ids, s, q, self.config.base_reach, self.config.observe_humans)[a:b]

    def _mocap(self, data, info):
        return scene.set_mocap(self._ids, data, info)

    # -- dynamics ----------------------------------------------------------------------------

    def _reset(self, key: jax.Array, params: OrchardParams) -> State:
        k_layout, k_arm = jax.random.split(key)
        ks, layout, base = scene.draw(k_layout, params)
        info, base = scene.finish(*self.arrange(ks, layout, base, params))
        info.update(t=jnp.zeros((), jnp.int32), target=jnp.zeros((), jnp.int32),
                    picked=jnp.zeros(X.N_APPLES), touching=jnp.zeros(()), arrived=jnp.zeros(()))
        qpos = jnp.zeros(self.mj_model.nq).at[self._q_base].set(base)
        arm = jnp.asarray(HOME) + jax.random.uniform(k_arm, (6,), minval=-0.1, maxval=0.1)
        qpos = qpos.at[self._q_arm].set(arm)
        data = kinematics(self.mjx_model, self._mocap(self.make_data(qpos), info))
        s = self._sense(data, info)
        info["arrived"] = (s["d_goal"] <= self.config.base_reach).astype(jnp.float32)
        info["touching"] = jnp.maximum(jnp.max(s["link_touch"]), s["base_touch"])
        info.update(ee=s["ee"], d_ee=s["d_ee"], d_goal=s["d_goal"])
        zero = jnp.zeros(())
        metrics = {k: zero for k in STEP_METRICS + tuple(f"reward/{k}" for k in self.reward_scales())}
        return State(data=data, obs=self._observe(s, qpos), reward=zero, done=zero, metrics=metrics,
                     info=info, params=params)

    def _control(self, data, action: jax.Array) -> jax.Array:
        """float32 [9]: the velocity servos' commands (platform x, y [m/s], yaw rate [rad/s],
        joints [rad/s]) for the task's `action`, an idle arm stowed (`idle_arm`)."""
        cfg = self.config
        full = jnp.zeros(8).at[self._actions].set(jnp.clip(action, -1.0, 1.0))
        yaw = data.qpos[self._q_base[2]]
        v = full[6] * cfg.base_speed
        arm = full[:6] * cfg.arm_speed
        if cfg.idle_arm == "stow":
            stow = jnp.clip(cfg.stow_gain * (jnp.asarray(HOME) - data.qpos[self._q_arm]), -cfg.arm_speed, cfg.arm_speed)
            arm = jnp.where(jnp.all(full[:6] == 0.0), stow, arm)
        return jnp.concatenate([jnp.stack([v * jnp.cos(yaw), v * jnp.sin(yaw), full[7] * cfg.base_turn]), arm])

    def _walk_humans(self, data, info: dict) -> dict:
        """`info` with the humans one step further (stopping short of the robot in `data` if
        they yield), turning at their lane's ends."""
        cfg, info = self.config, dict(info)
        x = info["human_x"] + info["human_dir"] * info["human_speed"] * self.dt
        if cfg.humans_yield:
            now = self.human_clearance(data, jnp.stack([info["human_x"], info["human_y"]], -1))
            ahead = self.human_clearance(data, jnp.stack([x, info["human_y"]], -1))
            x = jnp.where((ahead < cfg.human_yield_gap) & (ahead < now), info["human_x"], x)
        lo, hi = info["human_lane"][:, 0], info["human_lane"][:, 1]
        turn = (x > hi) | (x < lo)
        info["human_x"] = jnp.clip(x, lo, hi)
        info["human_dir"] = jnp.where(turn, -info["human_dir"], info["human_dir"])
        return info

    def _events(self, state: State, s: dict) -> dict:
        """This step's events: `touch_goal` (the end-effector picks the target apple),
        `arrived` (the platform within `base_reach` of it), `touching` (anything),
        `collision` (touching, not touching the step before), and the skin distances
        normalised and clipped to [0, 1] (`d_links` [6], `d_base`)."""
        touching = jnp.maximum(jnp.max(s["link_touch"]), s["base_touch"])
        return dict(touch_goal=(s["d_ee"] <= PICK_DISTANCE).astype(jnp.float32),
                    arrived=(s["d_goal"] <= self.config.base_reach).astype(jnp.float32),
                    touching=touching, collision=touching * (1.0 - state.info["touching"]),
                    d_links=jnp.clip(s["d_links"] / SENSE_ARM, 0.0, 1.0),
                    d_base=jnp.clip(s["d_base"] / SENSE_BASE, 0.0, 1.0))

    def _step(self, state: State, action: jax.Array) -> State:
        ctrl = self._control(state.data, action)
        info = self._walk_humans(state.data, state.info)
        data = self.physics_step(self._mocap(state.data, info), ctrl)
        s = self._sense(data, info)
        ev = self._events(state, s)
        scales, terms = self.reward_scales(), self.reward_terms(state, s, ev)
        scaled = {k: scales[k] * terms[k] for k in scales}
        picked = self.picked(ev)
        metrics = {"picked": picked, "apples": state.metrics["apples"] + picked, "touching": ev["touching"],
                   "collision": ev["collision"], "human_collision": ev["collision"] * s["human_touch"],
                   "base_travel": jnp.linalg.norm(s["base_xy"] - state.data.qpos[self._q_base[:2]]),
                   "arm_path": jnp.linalg.norm(s["ee"] - state.info["ee"]),
                   **{f"reward/{k}": v for k, v in scaled.items()}}
        data, info, s = self.advance(state, data, info, s, ev)
        info.update(t=state.info["t"] + 1, touching=ev["touching"], ee=s["ee"], d_ee=s["d_ee"], d_goal=s["d_goal"])
        return state.replace(data=data, obs=self._observe(s, data.qpos), reward=sum(scaled.values()),
                             done=self.terminate(info, ev), metrics=metrics, info=info)
