"""Physics backends behind `hrljax.envs.mjx_env.MjxEnv`: `"mjx"` and `"c"`.

* `"mjx"`: `mjx.step` traced into the program (any JAX device; long compiles, and on a CPU
  its constraint solver makes it the slow way to step MuJoCo).
* `"c"`: the MuJoCo C library, called from inside the jitted program through one
  `jax.pure_callback` per control step. The callback takes the whole batch (every `vmap` —
  seeds × envs × sweep points — folds into its leading axes, `vmap_method="broadcast_all"`) and
  runs `n_frames` substeps of `mj_step` per element with `mujoco.rollout.rollout`, threaded
  over the cores (a persistent pool), so Python is entered once per control step, not per env.
* `"auto"`: `"c"` when JAX's default backend is the CPU, `"mjx"` on GPU/TPU.
* `"default"` (every env config's default): the `HRLJAX_PHYSICS` environment variable (`c`,
  `mjx` or `auto`) if it is set, else `"mjx"`; `docs/backends.md` says why MJX stays the
  default. An explicit `"mjx"`, `"c"` or `"auto"` wins over the variable.

Why a callback and not a JAX library: nothing steps MuJoCo's C physics under `jit` without
one; `pure_callback` keeps the program pure (same state in, same state out), so `jit`,
`vmap`, `lax.scan` and checkpoints work unchanged.

The state stays an `mjx.Data` in the JAX pytree (so checkpoints hold it): the callback reads
`time`, `qpos`, `qvel`, `act`, `qacc_warmstart`, `ctrl`, `mocap_pos` and
`mocap_quat` and writes back `time`, `qpos`, `qvel`, `act`, `qacc_warmstart` and the
kinematics the envs read — `xpos`, `xquat`, `xmat`, `site_xpos`, `site_xmat` — with
`mjx.step`'s semantics: the forward pass of the last substep, i.e. at that substep's starting
`qpos` (frame sensors appended to a private copy of the model return them). Every other field
(contacts, `qacc`, forces, `sensordata`) is left as it came in: no env reads them.

Precision: the state is float32 between control steps (`jax_enable_x64` stays off, as for
every agent); the C library computes the `n_frames` substeps in float64 and the result is
rounded once per control step. The warm start MuJoCo does not return from a rollout: it is carried as the last
substep's `(qvel' − qvel) / timestep` (the solver's acceleration for the Euler integrator; a
starting guess only, it changes no converged result beyond solver tolerance).

Non-finite guard: MuJoCo resets an element whose state turns non-finite (`mj_checkPos` /
`Vel` / `Acc`) instead of returning NaN; the callback sees the reset as a jump of `time` and
returns NaN `qpos` / `qvel` for that element, so the env's guard fires as on MJX.
"""

from __future__ import annotations

import os
import pathlib
import threading

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx, rollout

PHYSICS = ("default", "auto", "mjx", "c")
"""Valid values of an env's `physics` setting (module docstring)."""
ENV_VAR = "HRLJAX_PHYSICS"
"""Environment variable that `"default"` obeys when set (`c`, `mjx` or `auto`)."""
DEFAULT = "mjx"
"""The backend `"default"` means when `HRLJAX_PHYSICS` is unset."""

_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS
_MOCAP = mujoco.mjtState.mjSTATE_MOCAP_POS | mujoco.mjtState.mjSTATE_MOCAP_QUAT
_CONTROL = mujoco.mjtState.mjSTATE_CTRL
_AXES = (mujoco.mjtSensor.mjSENS_FRAMEXAXIS, mujoco.mjtSensor.mjSENS_FRAMEYAXIS, mujoco.mjtSensor.mjSENS_FRAMEZAXIS)


def resolve_physics(physics: str) -> str:
    """`"mjx"` or `"c"` for an env's `physics` setting (`"default"` and `"auto"` resolved as the
    module docstring says); ValueError naming the setting or the variable and the valid values."""
    if physics not in PHYSICS:
        raise ValueError(f"physics must be one of {', '.join(PHYSICS)}; got {physics!r}")
    if physics == "default":
        physics = os.environ.get(ENV_VAR, "") or DEFAULT
        if physics not in PHYSICS[1:]:
            raise ValueError(f"environment variable {ENV_VAR} must be one of {', '.join(PHYSICS[1:])}; "
                             f"got {physics!r}")
    if physics == "auto":
        physics = "c" if jax.default_backend() == "cpu" else "mjx"
    return physics


def default_threads() -> int:
    """Threads the C backend steps a batch on: the CPU cores this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def frame_sensor_model(xml_path: pathlib.Path, model: mujoco.MjModel) -> tuple[mujoco.MjModel, int]:
    """`xml_path`'s model with frame sensors appended for every body (but the world) and site.

    Per body `b ≥ 1`: framepos (`xpos`), framequat (`xquat`), frame x/y/z axes (the columns
    of `xmat`): 16 values. Per site: framepos and the three axes: 12 values. Returns the model
    and the address of the first appended value in `sensordata`. The physics is unchanged
    (sensors only read the forward pass); names must be unique and present (checked).
    """
    spec = mujoco.MjSpec.from_file(str(xml_path))
    for kind, n, objtype, extra in (("body", model.nbody, mujoco.mjtObj.mjOBJ_XBODY, True),
                                    ("site", model.nsite, mujoco.mjtObj.mjOBJ_SITE, False)):
        for i in range(1 if kind == "body" else 0, n):
            name = getattr(model, kind)(i).name
            if not name:
                raise ValueError(f"{xml_path}: {kind} {i} has no name; the C backend needs named {kind}s")
            types = (mujoco.mjtSensor.mjSENS_FRAMEPOS,) + ((mujoco.mjtSensor.mjSENS_FRAMEQUAT,) if extra else ()) + _AXES
            for t in types:
                spec.add_sensor(name=f"_c_{kind}_{i}_{int(t)}", type=t, objtype=objtype, objname=name)
    m = spec.compile()
    if (m.nq, m.nv, m.nu, m.nbody, m.nsite, m.nmocap) != (model.nq, model.nv, model.nu, model.nbody, model.nsite,
                                                         model.nmocap):
        raise ValueError(f"{xml_path}: the model with frame sensors differs in size from the env's model")
    return m, int(m.nsensordata - 16 * (model.nbody - 1) - 12 * model.nsite)


class CPhysics:
    """The MuJoCo C library as an env's physics: `step(data, ctrl)` inside `jit`/`vmap`.

    Args:
      xml_path: the env's MJCF file (the C model is rebuilt from it with frame sensors).
      model: the env's `MjModel` (sizes and names).
      n_frames: substeps per control step (≥ 1), run in C with `ctrl` and mocap held fixed.
      nthread: threads for a batch (default: the usable cores).
    """

    def __init__(self, xml_path: pathlib.Path, model: mujoco.MjModel, n_frames: int, nthread: int | None = None):
        self.model, self._sensor_adr = frame_sensor_model(xml_path, model)
        self.n_frames = int(n_frames)
        self.nthread = int(nthread or default_threads())
        self._datas = [mujoco.MjData(self.model) for _ in range(self.nthread)]
        self._spec = _CONTROL | (_MOCAP if model.nmocap else 0)
        self._h = float(model.opt.timestep)
        m = self.model
        self._sizes = ((1, m.nq, m.nv, m.na, m.nv, m.nu, 3 * m.nmocap, 4 * m.nmocap),
                       (1, m.nq, m.nv, m.na, m.nv, 16 * (m.nbody - 1) + 12 * m.nsite))
        self._in_edges = np.cumsum((0,) + self._sizes[0])
        # with several XLA devices each device calls back with its shard, concurrently: the
        # MjData and the persistent pool serve one call at a time (each call threads over the cores)
        self._lock = threading.Lock()
        self.calls = 0
        """Host calls so far (each one batch of one control step), for tests and profiles."""

    def sizes(self) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """Column counts of the packed callback input `(time, qpos, qvel, act, warm, ctrl, mocap_pos,
        mocap_quat)` and output `(time, qpos, qvel, act, warm, frames)` rows."""
        return self._sizes

    def host_step(self, packed: np.ndarray) -> np.ndarray:
        """The callback: `packed` float32 [L..., sum(sizes()[0])], the input fields side by side
        (one array, so the transfer is one buffer each way) → the new `(time, qpos, qvel, act, warm,
        frames)` side by side, float32 [L..., sum(sizes()[1])] (module docstring for the meaning and
        the non-finite rule)."""
        with self._lock:
            return self._host_step(packed)

    def _host_step(self, packed):
        self.calls += 1
        m, lead = self.model, np.shape(packed)[:-1]
        n = int(np.prod(lead))
        x = np.asarray(packed, np.float64).reshape(n, -1)
        ins = self._in_edges
        t0, w = x[:, :1], x[:, ins[4]:ins[5]]
        state = np.ascontiguousarray(x[:, :ins[4]])  # time, qpos, qvel, act: mjSTATE_FULLPHYSICS
        u = x[:, ins[5]:] if m.nmocap else x[:, ins[5]:ins[6]]
        control = np.ascontiguousarray(np.broadcast_to(u[:, None], (n, self.n_frames, u.shape[1])))
        states, sens = rollout.rollout(m, self._datas, state, control, control_spec=self._spec,
                                       initial_warmstart=np.ascontiguousarray(w), persistent_pool=True)
        last = states[:, -1]
        v = x[:, ins[2]:ins[3]]
        prev_v = states[:, -2, 1 + m.nq:1 + m.nq + m.nv] if self.n_frames > 1 else v
        # an element MuJoCo reset (its state went non-finite) restarts its clock: report NaN instead
        bad = ~(np.abs(last[:, 0] - t0[:, 0] - self.n_frames * self._h) < 0.5 * self._h)
        bad |= ~np.all(np.isfinite(state), 1)
        out = np.empty((n, sum(self._sizes[1])), np.float32)
        k = 1 + m.nq + m.nv + m.na
        out[:, :k] = last[:, :k]
        out[bad, 1:1 + m.nq + m.nv] = np.nan
        out[:, k:k + m.nv] = (last[:, 1 + m.nq:1 + m.nq + m.nv] - prev_v) / self._h
        out[:, k + m.nv:] = sens[:, -1, self._sensor_adr:]
        return out.reshape(lead + out.shape[1:])

    def step(self, data: mjx.Data, ctrl: jax.Array) -> mjx.Data:
        """`n_frames` C substeps of `data` with `ctrl` [nu]; returns the fields the module
        docstring lists (any `vmap` around it batches into the one callback)."""
        m = self.model
        fields = (data.time, data.qpos, data.qvel, data.act, data.qacc_warmstart, ctrl, data.mocap_pos, data.mocap_quat)
        packed = jnp.concatenate([jnp.ravel(jnp.asarray(x, jnp.float32)) for x in fields])
        out_cols = self.sizes()[1]
        out = jax.pure_callback(self.host_step, jax.ShapeDtypeStruct((sum(out_cols),), jnp.float32), packed,
                                vmap_method="broadcast_all")
        t, q, v, a, w, frames = jnp.split(out, np.cumsum(out_cols)[:-1])
        return data.replace(time=t[0], qpos=q, qvel=v, act=a, qacc_warmstart=w, ctrl=ctrl,
                            **unpack_frames(frames, m.nbody, m.nsite))


def unpack_frames(frames: jax.Array, nbody: int, nsite: int) -> dict[str, jax.Array]:
    """The kinematics fields from the appended frame sensors' values `frames` [16 (nbody−1) + 12 nsite]:
    `xpos` [nbody, 3], `xquat` [nbody, 4], `xmat` [nbody, 3, 3], `site_xpos` [nsite, 3],
    `site_xmat` [nsite, 3, 3]; the world body at the origin, unrotated."""
    body = frames[: 16 * (nbody - 1)].reshape(nbody - 1, 16)
    site = frames[16 * (nbody - 1):].reshape(nsite, 12)
    xmat = jnp.swapaxes(body[:, 7:].reshape(-1, 3, 3), -1, -2)  # sensors give the columns
    return dict(
        xpos=jnp.concatenate([jnp.zeros((1, 3)), body[:, :3]]),
        xquat=jnp.concatenate([jnp.array([[1.0, 0.0, 0.0, 0.0]]), body[:, 3:7]]),
        xmat=jnp.concatenate([jnp.eye(3)[None], xmat]),
        site_xpos=site[:, :3],
        site_xmat=jnp.swapaxes(site[:, 3:].reshape(-1, 3, 3), -1, -2),
    )
