"""The Panda's robot base: the arm on its table, the target and the moving obstacle, shared by
its three tasks.

`PandaBase` holds what the tasks have in common (`hrljax.envs.panda.panda`'s docstring): the
model ids, the velocity commands held inside the joint ranges, the obstacle's motion and its
carry-over between episodes, the capsule distances, the reset and the state. A task
(`tasks/`) is a thin subclass that sets `task`, whether it sees the obstacle, and its reward
terms (`reward_terms`, each scaled by `reward_scales` from the config). The reward is
`Σ_k scale_k · term_k`; each scaled term is logged every step as `reward/<term>` in
`State.metrics` (they add up to the reward; `r_t`, `r_o`, `r_s` keep their old names too) and
summed per episode in training logs (`episode_metrics`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from hrljax.envs import geometry as G
from hrljax.envs.base import Bounds, State
from hrljax.envs.mjx_env import MjxEnv, kinematics
from hrljax.envs.panda import build_xml as X
from hrljax.envs.panda.scene import (
    N_TARGET_DRAWS,
    OBSTACLE_REGION,
    TARGET_CLEARANCE,
    TARGET_REGION,
    VECTOR_BOUND,
    PandaParams,
    scenario_params,
)


class PandaBase(MjxEnv):
    """The Panda arm, its table, target and moving obstacle; a task subclass sets `task`
    and its reward."""

    task: str = ""
    """The task's name in `TASKS` (the registry name is `panda_<task>`)."""
    observe_obstacle: bool = True
    """Whether the observation ends with the end-effector-to-obstacle vector (3)."""

    def __init__(self, config):
        """`config`: a `PandaConfig`."""
        super().__init__(X.XML_PATH, config.n_frames, config.physics)
        self.config = config
        m = self.mj_model

        def bid(name):
            i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
            if i < 0:
                raise ValueError(f"{self.xml_path}: no body {name!r}; run `make xml`")
            return i

        self._cap_body = np.array([bid(b) for b, *_ in X.CAPSULES], np.int32)
        self._cap_a = np.array([a for _, a, _, _ in X.CAPSULES], np.float32)
        self._cap_b = np.array([b for _, _, b, _ in X.CAPSULES], np.float32)
        self._cap_r = np.array([r for *_, r in X.CAPSULES], np.float32)
        self._ee = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ee")
        self._m_target = int(m.body_mocapid[bid("target")])
        self._m_obstacle = int(m.body_mocapid[bid("obstacle")])
        self._vmax = np.array(X.VELOCITY_LIMITS, np.float32)
        self._q_lo, self._q_hi = (np.array(x, np.float32) for x in zip(*X.JOINT_LIMITS))
        self._moving = np.array([b != "world" for b, *_ in X.CAPSULES])
        d = mujoco.MjData(m)
        d.qpos[:] = X.READY
        mujoco.mj_kinematics(m, d)
        self._ready_ee = np.array(d.site_xpos[self._ee], np.float32)

    # -- declared spaces ---------------------------------------------------------------------

    @property
    def observation_bounds(self) -> Bounds:
        """Joint ranges, ±1.05 × the speed limits, ±`VECTOR_BOUND` for the vectors."""
        q = np.array(X.JOINT_LIMITS, np.float32)
        n_vec = 6 if self.observe_obstacle else 3
        low = np.concatenate([q[:, 0], -1.05 * self._vmax, -VECTOR_BOUND * np.ones(n_vec)])
        high = np.concatenate([q[:, 1], 1.05 * self._vmax, VECTOR_BOUND * np.ones(n_vec)])
        return Bounds(low=low, high=high)

    @property
    def action_bounds(self) -> Bounds:
        """[−1, 1] per joint (fractions of its speed limit)."""
        return Bounds(low=[-1.0] * 7, high=[1.0] * 7)

    @property
    def episode_length(self) -> int:
        """Time limit [control steps]."""
        return self.config.episode_length

    @property
    def episode_metrics(self) -> tuple[str, ...]:
        """Summed per episode in training logs: success and collision (rates), `d_min` and
        `d_target` (÷ episode length: the averages of the Panda study's Figure 6.6), `table`,
        and every reward term (`reward/<term>`)."""
        return ("success", "collision", "d_min", "d_target", "table") + tuple(f"reward/{k}" for k in self.reward_scales())

    # -- what a task file decides ------------------------------------------------------------

    def reward_scales(self) -> dict[str, float]:
        """Term name → its scale in the reward (from the config; 1 for a term without a field)."""
        raise NotImplementedError

    def reward_terms(self, s: dict, ev: dict) -> dict[str, jax.Array]:
        """Term name → float32 [] unscaled value, from the sensed `s` (`_sense`) and the step's
        events `ev` (`_events`)."""
        raise NotImplementedError

    def default_params(self) -> PandaParams:
        """Random scenes (`scenario = 0`); the fixed-scenario fields hold scenario 0's values."""
        return scenario_params(0).replace(scenario=jnp.float32(0.0))

    # -- geometry ----------------------------------------------------------------------------

    def capsules(self, data: mjx.Data) -> tuple[jax.Array, jax.Array]:
        """World endpoints `(a, b)` [n_capsules, 3] [m] of the robot's capsules (after kinematics)."""
        pos, mat = data.xpos[self._cap_body], data.xmat[self._cap_body]
        a = pos + jnp.einsum("nij,nj->ni", mat, self._cap_a)
        b = pos + jnp.einsum("nij,nj->ni", mat, self._cap_b)
        return a, b

    def d_min(self, data: mjx.Data, obstacle: jax.Array, capsules=None) -> jax.Array:
        """Exact minimum distance [m] from any robot capsule to the obstacle box centred at
        `obstacle` [3] (negative: penetration depth); `capsules`: `capsules` if already
        computed."""
        a, b = self.capsules(data) if capsules is None else capsules
        d = G.segment_box_distance(a, b, obstacle, jnp.zeros(()), jnp.asarray(X.OBSTACLE_HALF)) - self._cap_r
        return jnp.min(d)

    # -- the obstacle ------------------------------------------------------------------------

    def _draw_leg(self, key: jax.Array) -> tuple[jax.Array, jax.Array]:
        """A random waypoint [3] in `OBSTACLE_REGION` and speed [] [m/s]."""
        k_w, k_s = jax.random.split(key)
        lo, hi = (jnp.asarray(x, jnp.float32) for x in OBSTACLE_REGION)
        waypoint = jax.random.uniform(k_w, (3,), minval=lo, maxval=hi)
        speed = jax.random.uniform(k_s, (), maxval=self.config.obstacle_speed_max)
        return waypoint, speed

    def _move_obstacle(self, info: dict, params: PandaParams) -> dict:
        """`info` with the obstacle one control step further along its path."""
        pos, goal, speed = info["obstacle"], info["waypoint"], info["obstacle_speed"]
        gap = goal - pos
        dist = jnp.linalg.norm(gap)
        step = speed * self.dt
        arrived = dist <= step
        pos = jnp.where(arrived, goal, pos + gap / jnp.maximum(dist, 1e-9) * step)
        fixed = params.scenario > 0.5
        # random scenes: stop short of the target's clearance and turn to a new waypoint
        blocked = (~fixed) & (jnp.linalg.norm(pos[:2] - info["target"][:2]) < TARGET_CLEARANCE)
        blocked &= jnp.linalg.norm(pos[:2] - info["target"][:2]) < jnp.linalg.norm(info["obstacle"][:2] - info["target"][:2])
        pos = jnp.where(blocked, info["obstacle"], pos)
        arrived |= blocked
        key, k_leg = jax.random.split(info["obstacle_key"])
        random_goal, random_speed = self._draw_leg(k_leg)
        # fixed scenario: shuttle between the two ends at the given speed
        other_end = jnp.where(jnp.allclose(goal, params.obstacle_end), params.obstacle_start, params.obstacle_end)
        new_goal = jnp.where(fixed, other_end, random_goal)
        new_speed = jnp.where(fixed, params.obstacle_speed, random_speed)
        return dict(info, obstacle=pos, obstacle_key=key, waypoint=jnp.where(arrived, new_goal, goal),
                    obstacle_speed=jnp.where(arrived, new_speed, speed))

    def _mocap(self, data: mjx.Data, info: dict) -> mjx.Data:
        pos = data.mocap_pos.at[self._m_target].set(info["target"]).at[self._m_obstacle].set(info["obstacle"])
        return data.replace(mocap_pos=pos)

    # -- sensing -----------------------------------------------------------------------------

    def _sense(self, data: mjx.Data, info: dict) -> dict:
        ee = data.site_xpos[self._ee]
        a, b = self.capsules(data)
        lowest = jnp.minimum(a[:, 2], b[:, 2]) - self._cap_r
        table = jnp.any((lowest < 0.0) & self._moving).astype(jnp.float32)
        return dict(ee=ee, d_target=jnp.linalg.norm(info["target"] - ee), d_min=self.d_min(data, info["obstacle"], (a, b)),
                    table=table)

    def _observe(self, data: mjx.Data, info: dict, s: dict) -> jax.Array:
        parts = [data.qpos, data.qvel, info["target"] - s["ee"]]
        if self.observe_obstacle:
            parts.append(info["obstacle"] - s["ee"])
        bounds = self.observation_bounds
        return jnp.clip(jnp.concatenate(parts), bounds.low, bounds.high).astype(jnp.float32)

    # -- dynamics ----------------------------------------------------------------------------

    def _pick_target(self, draws: jax.Array, obstacle: jax.Array, params: PandaParams,
                     blocked: jax.Array, beside: jax.Array) -> jax.Array:
        """The first of the candidate targets `draws` [N, 3] clear of the `obstacle` [3]
        (`TARGET_CLEARANCE`; the farthest if none is) — or, if `blocked` (bool []), the
        clear one whose path from the ready pose's end-effector passes closest to the obstacle
        (`PandaConfig.blocked_share`), or, if `beside` (bool []), the clear one nearest the
        obstacle (`PandaConfig.beside_share`) — or the fixed scenario's target."""
        gap = jnp.linalg.norm(draws[:, :2] - obstacle[:2], axis=-1)
        clear = gap >= TARGET_CLEARANCE
        first = jnp.where(jnp.any(clear), jnp.argmax(clear), jnp.argmax(gap))
        start = jnp.broadcast_to(jnp.asarray(self._ready_ee[:2]), draws[:, :2].shape)
        off_path = G.point_segment_distance(obstacle[:2], start, draws[:, :2])
        nearest_clear = lambda score: jnp.where(jnp.any(clear), jnp.argmin(jnp.where(clear, score, jnp.inf)), first)  # noqa: E731
        pick = jnp.where(blocked, nearest_clear(off_path), jnp.where(beside, nearest_clear(gap), first))
        return jnp.where(params.scenario > 0.5, params.target, draws[pick]).astype(jnp.float32)

    def _reset(self, key: jax.Array, params: PandaParams) -> State:
        k_target, k_obstacle, k_leg, k_run, k_blocked = jax.random.split(key, 5)
        fixed = params.scenario > 0.5
        lo, hi = (jnp.asarray(x, jnp.float32) for x in TARGET_REGION)
        draws = jax.random.uniform(k_target, (N_TARGET_DRAWS, 3), minval=lo, maxval=hi)
        olo, ohi = (jnp.asarray(x, jnp.float32) for x in OBSTACLE_REGION)
        obstacle = jnp.where(fixed, params.obstacle_start, jax.random.uniform(k_obstacle, (3,), minval=olo, maxval=ohi))
        waypoint, speed = self._draw_leg(k_leg)
        u = jax.random.uniform(k_blocked)  # one draw decides the target rule: behind, beside or first clear
        blocked = u < self.config.blocked_share
        beside = (~blocked) & (u < self.config.blocked_share + self.config.beside_share)
        info = dict(
            t=jnp.zeros((), jnp.int32), target=self._pick_target(draws, obstacle, params, blocked, beside),
            target_draws=draws, blocked=blocked, beside=beside,
            obstacle=obstacle.astype(jnp.float32),
            waypoint=jnp.where(fixed, params.obstacle_end, waypoint).astype(jnp.float32),
            obstacle_speed=jnp.where(fixed, params.obstacle_speed, speed).astype(jnp.float32),
            obstacle_key=k_run, streak=jnp.zeros(()), succeeded=jnp.zeros(()), collided=jnp.zeros(()),
        )
        data = kinematics(self.mjx_model, self._mocap(self.make_data(jnp.asarray(X.READY, jnp.float32)), info))
        return self._finish_reset(data, info, params)

    def _finish_reset(self, data: mjx.Data, info: dict, params: PandaParams) -> State:
        """The reset state around `data` (kinematics done) and `info` (the scene)."""
        s = self._sense(data, info)
        info.update(d_min=s["d_min"], d_target=s["d_target"])
        zero = jnp.zeros(())
        metrics = {k: zero for k in ("success", "collision", "colliding", "r_t", "r_o", "r_s", "table")
                   + tuple(f"reward/{k}" for k in self.reward_scales())}
        metrics.update(d_min=s["d_min"], d_target=s["d_target"])
        return State(data=data, obs=self._observe(data, info, s), reward=zero, done=zero, metrics=metrics,
                     info=info, params=params)

    def carry_over(self, old: State, new: State) -> State:
        """The fresh episode `new` with the obstacle (position, path, speed, key) of the ending
        episode `old`: the obstacle is not reset between episodes (module docstring)."""
        fixed = new.params.scenario > 0.5  # a fixed scenario restarts its obstacle path instead
        keep = ("obstacle", "waypoint", "obstacle_speed", "obstacle_key")
        info = dict(new.info, **{k: jnp.where(fixed, new.info[k], old.info[k]) for k in keep})
        info["target"] = self._pick_target(info["target_draws"], info["obstacle"], new.params, info["blocked"],
                                           info["beside"])
        data = kinematics(self.mjx_model, self._mocap(new.data, info))  # the moved mocap bodies too
        state = self._finish_reset(data, info, new.params)
        return state.replace(metrics=new.metrics)

    def _events(self, state: State, s: dict) -> dict:
        """This step's events (float32 [] flags): `colliding` (`d_min < τ_o` or a capsule below
        the table top), `reached` (`d_target < τ_s`), `penalised` (what `R_o` and `R_s` see:
        `colliding`, or within `τ_o + reward_margin`), and the episode's first `success`
        (`success_steps` good steps in a row) and `collision`, with the running `streak`."""
        cfg = self.config
        colliding = jnp.maximum((s["d_min"] < cfg.tau_o).astype(jnp.float32), s["table"])
        reached = (s["d_target"] < cfg.tau_s).astype(jnp.float32)
        penalised = colliding
        if cfg.reward_margin > 0:  # static: the study's reward has none
            penalised = jnp.maximum((s["d_min"] < cfg.tau_o + cfg.reward_margin).astype(jnp.float32), s["table"])
        streak = (state.info["streak"] + 1.0) * reached * (1.0 - colliding)
        success = (streak >= cfg.success_steps).astype(jnp.float32) * (1.0 - state.info["succeeded"])
        return dict(colliding=colliding, reached=reached, penalised=penalised, streak=streak, success=success,
                    collision=colliding * (1.0 - state.info["collided"]))

    def _step(self, state: State, action: jax.Array) -> State:
        info = self._move_obstacle(dict(state.info), state.params)
        q = state.data.qpos
        ctrl = jnp.clip(jnp.clip(action, -1.0, 1.0) * self._vmax, (self._q_lo - q) / self.dt, (self._q_hi - q) / self.dt)
        # state.data's kinematics are those of its qpos (this step's last line, or the reset's): reused
        data = self.physics_step(self._mocap(state.data, info), ctrl, kinematics_done=True)
        data = kinematics(self.mjx_model, data)  # sense at the new joint angles, not the substep's start
        s = self._sense(data, info)
        ev = self._events(state, s)
        scales, terms = self.reward_scales(), self.reward_terms(s, ev)
        scaled = {k: scales[k] * terms[k] for k in scales}
        info.update(t=state.info["t"] + 1, streak=ev["streak"],
                    succeeded=jnp.maximum(state.info["succeeded"], ev["success"]),
                    collided=jnp.maximum(state.info["collided"], ev["colliding"]), d_min=s["d_min"],
                    d_target=s["d_target"])
        zero = jnp.zeros(())
        metrics = dict(success=ev["success"], collision=ev["collision"], colliding=ev["colliding"],
                       r_t=scaled.get("r_t", zero), r_o=scaled.get("r_o", zero), r_s=scaled.get("r_s", zero),
                       d_min=s["d_min"], d_target=s["d_target"], table=s["table"],
                       **{f"reward/{k}": v for k, v in scaled.items()})
        done = ev["success"] if self.config.end_on_success else zero
        return state.replace(data=data, obs=self._observe(data, info, s), reward=sum(scaled.values()),
                             done=done, metrics=metrics, info=info)
