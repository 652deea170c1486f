"""`MjxEnv`: an `Env` whose physics is an MJCF model stepped by MJX.

A subclass supplies `_reset(key, params) -> State` and `_step(state, action) -> State` and
uses `MjxEnv.make_data` / `MjxEnv.physics_step`. This base adds what every robot
env needs and none should write twice:

* the physics backend seam: `MjxEnv.physics_step` runs `mjx.step` (`physics="mjx"`) or the
  MuJoCo C library through one batched callback (`"c"`, `hrljax.envs.physics`); `"auto"` picks
  C on a CPU and MJX on GPU/TPU; `"default"` is `HRLJAX_PHYSICS` if set, else `"mjx"`. The state
  is an `mjx.Data` either way, and the fields the envs read (`qpos`, `qvel`, `mocap_*`, `xpos`,
  `xmat`, `site_xpos`) mean the same on both (docs/backends.md);

* loading `envs_xml/<path>` (errors name the file and line) and putting it on the device;
* `n_frames` physics substeps per control step (`dt = n_frames · timestep`);
* a non-finite guard: a step whose `qpos`/`qvel` went NaN or ±inf ends the episode
  (`done = 1`), keeps the last finite observation, zeroes the reward and counts the event in
  `metrics["nonfinite"]`; auto-reset then restores a finite state. Nothing continues silently.

Note (`docs/performance.md`): the numpy fields of `mjx.Model` are compile-time constants. Per-episode
variation belongs in `mjx.Data` (`qpos`, `mocap_pos`) or in the env's `params` pytree.
"""

from __future__ import annotations

import abc
import pathlib
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
from mujoco import mjx

from hrljax.envs.base import Env, State
from hrljax.envs.loader import load_model, resolve
from hrljax.envs.physics import CPhysics, resolve_physics


class MjxEnv(Env):
    """Base for MJX environments.

    Args:
      xml_path: MJCF file, absolute or relative to `envs_xml/`.
      n_frames: physics substeps per control step (≥ 1).
      physics: `"mjx"`, `"c"`, `"auto"` or `"default"` (`hrljax.envs.physics.resolve_physics`).
    """

    unroll_substeps: bool = True
    """Unroll the `n_frames` substeps in `physics_step` (faster steps, longer compiles)."""

    def __init__(self, xml_path: str | pathlib.Path, n_frames: int, physics: str = "default"):
        if int(n_frames) < 1:
            raise ValueError(f"n_frames must be a positive integer, got {n_frames!r}")
        self.xml_path = resolve(xml_path)
        self.mj_model: mujoco.MjModel = load_model(self.xml_path)
        self.mjx_model: mjx.Model = mjx.put_model(self.mj_model)
        self.n_frames = int(n_frames)
        self._data_template: mjx.Data = mjx.make_data(self.mjx_model)
        self.physics: str = resolve_physics(physics)
        """The backend this instance steps with: `"mjx"` or `"c"`."""
        self._c = CPhysics(self.xml_path, self.mj_model, self.n_frames) if self.physics == "c" else None

    @property
    def dt(self) -> float:
        """Control period [s]: `n_frames` × the model's timestep."""
        return self.n_frames * float(self.mj_model.opt.timestep)

    def make_data(self, qpos: jax.Array, qvel: jax.Array | None = None, **fields: jax.Array) -> mjx.Data:
        """Fresh physics data at `qpos` [nq] (and `qvel` [nv], default 0; e.g. `mocap_pos`).

        Every other field (warm start, contacts, actuator state) is the model's initial value, so
        no trace of a previous episode leaks into a reset.
        """
        qvel = jnp.zeros(self.mj_model.nv) if qvel is None else qvel
        return self._data_template.replace(qpos=qpos, qvel=qvel, **fields)

    def physics_step(self, data: mjx.Data, ctrl: jax.Array, kinematics_done: bool = False) -> mjx.Data:
        """Runs `n_frames` `mjx.step` calls with `ctrl` [nu] held fixed (the scan unrolled), or
        on the C backend `n_frames` `mj_step` calls in one callback (`CPhysics`).

        `kinematics_done`: `data` already holds the kinematics of its `qpos` (it comes from
        `mjx.kinematics`, e.g. an env that senses at the new joint angles after every step, as
        the Panda does), so the first substep skips that stage (`step_on_kinematics`): the
        same result, one kinematics pass fewer. A mocap body moved since that pass is seen at its
        old pose during the first substep, which matters only if its geoms take part in contacts.
        """
        if self._c is not None:  # kinematics_done changes nothing in C: mj_step's forward redoes them
            return self._c.step(data, ctrl)
        data = data.replace(ctrl=ctrl)
        n = self.n_frames
        if kinematics_done:
            data, n = step_on_kinematics(self.mjx_model, data), n - 1

        # Unrolled: XLA then fuses across substeps (+23 % env steps/s on PointMaze, 2 CPU cores);
        # a large model may turn it off (`unroll_substeps`) to compile in a fraction of the time.
        unroll = n if self.unroll_substeps else 1
        # A rolled substep's kinematics are the program's one jitted call (`kinematics`). An
        # unrolled one stays plain mjx.step: the envs that unroll (the points) compute kinematics
        # nowhere else, so there is nothing to share, and n inlined copies of the call looked slower
        # to compile (experiments/trace_reuse.py, physics_once)
        step = mjx_step if unroll == 1 else mjx.step

        def substep(d: mjx.Data, _):
            return step(self.mjx_model, d), None

        if n:
            data, _ = jax.lax.scan(substep, data, None, length=n, unroll=unroll)
        return data

    def reset(self, key: jax.Array, params: Any = None) -> State:
        """See `Env.reset`; adds `metrics["nonfinite"] = 0`."""
        state = self._reset(key, self._params(params))
        return state.replace(metrics={**state.metrics, "nonfinite": jnp.zeros(())})

    def step(self, state: State, action: jax.Array) -> State:
        """See `Env.step`; applies the non-finite guard described in the module docstring."""
        new = self._step(state, action)
        finite = jnp.all(jnp.isfinite(new.data.qpos)) & jnp.all(jnp.isfinite(new.data.qvel))
        finite &= jnp.all(jnp.isfinite(new.obs))
        return new.replace(
            obs=jnp.where(finite, new.obs, state.obs),
            reward=jnp.where(finite, new.reward, 0.0),
            done=jnp.where(finite, new.done, 1.0),
            metrics={**new.metrics, "nonfinite": 1.0 - finite.astype(jnp.float32)},
        )

    @abc.abstractmethod
    def _reset(self, key: jax.Array, params: Any) -> State:
        """Env-specific reset; `params` already resolved."""

    @abc.abstractmethod
    def _step(self, state: State, action: jax.Array) -> State:
        """Env-specific step; must carry every metric key that `_reset` creates."""


FORWARD_STAGES = (mjx.com_pos, mjx.camlight, mjx.tendon, mjx.crb, mjx.tendon_armature, mjx.factor_m, mjx.collision,
                  mjx.make_constraint, mjx.transmission, mjx.sensor_pos, mjx.fwd_velocity, mjx.sensor_vel,
                  mjx.fwd_actuation, mjx.fwd_acceleration, mjx.sensor_acc)
"""MJX 3.3.3's `forward` after `mjx.kinematics` and before the constraint solver, in its order
(all public `mjx` functions, each `(Model, Data) -> Data`). The pinned stack (`docs/performance.md`) keeps
it current; `step_on_kinematics` runs them and `make profile` times each one."""


@jax.jit
def kinematics(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    """`mjx.kinematics(m, d)`, traced once per program and batched once per `vmap`.

    Why a `jax.jit` call: an env computes the kinematics at several places in one program (the
    Panda: each substep, after the step, in the reset and in the auto-reset's carry-over); as a
    plain function each place traced MJX's body-tree scan again, several seconds each on 2 cores.
    JAX keeps one jitted call's jaxpr per argument shapes and its batched form per `vmap`
    (`hrljax.batching.batched_once` says where), so the later places cost nothing to
    trace, and XLA inlines the call (`experiments/trace_reuse.py`, `physics_once`).
    """
    return mjx.kinematics(m, d)


def step_on_kinematics(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    """`mjx.step(m, d)` for a `d` whose kinematics (`kinematics`) are already done.

    `FORWARD_STAGES`, then the solver and the model's integrator (`solve_and_integrate`).
    `tests/envs/test_physics_step.py` compares it with `mjx.step` (an arm built like the Panda,
    at a joint limit; PointMaze in contact), so a changed MJX fails there instead of drifting.

    Not a `jax.jit` call, as `kinematics` is: that would trace the Panda's physics once per
    step instead of twice, but the orchard's rollouts then differ from the plain function's in
    the sixth decimal after one step (XLA compiles the call into other code), and the committed
    tables would no longer come back bit for bit (`experiments/trace_reuse.py`, `physics_once`).
    """
    for stage in FORWARD_STAGES:
        d = stage(m, d)
    return solve_and_integrate(m, d)


def mjx_step(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    """`mjx.step(m, d)` as `kinematics`, then `step_on_kinematics`: the same stages
    in the same order (the same floats), with the kinematics traced once for the whole program."""
    return step_on_kinematics(m, kinematics(m, d))


def solve(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    """MJX's constraint solver as its `forward` runs it: with no constraint rows, no solver
    (`qacc = qacc_smooth`; MJX offers no public count of the rows)."""
    return d.replace(qacc=d.qacc_smooth) if d._impl.efc_J.size == 0 else mjx.solve(m, d)


def integrate(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    """The model's integrator, one step (`mjx.euler`, `mjx.implicit` or `mjx.rungekutta4`)."""
    integrator = m.opt.integrator
    if integrator == mjx.IntegratorType.EULER:
        return mjx.euler(m, d)
    if integrator == mjx.IntegratorType.IMPLICITFAST:
        return mjx.implicit(m, d)
    if integrator == mjx.IntegratorType.RK4:
        return mjx.rungekutta4(m, d)  # its later stages run MJX's full forward
    raise NotImplementedError(f"integrator {integrator!r}: not supported by MJX")


def solve_and_integrate(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    """`solve`, then `integrate`: the end of `mjx.step`."""
    return integrate(m, solve(m, d))
