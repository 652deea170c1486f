"""Episode bookkeeping as stacked wrappers: time limit, auto-reset, batching.

The usual stack is built by `wrap`: `VmapWrapper(AutoReset(TimeLimit(env)))`. Each
wrapper is itself an `Env` and forwards the declared spaces.
"""

from __future__ import annotations

import dataclasses
import warnings
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental.shard_map import shard_map

from hrljax.batching import ENV_AXIS, SEED_AXIS, any_over, batched_once
from hrljax.envs.base import Bounds, Env, State


class Wrapper(Env):
    """Forwards everything to `env`; subclasses override `reset` / `step`."""

    def __init__(self, env: Env):
        self.env = env

    @property
    def name(self) -> str:  # type: ignore[override]
        """The wrapped env's registry name."""
        return self.env.name

    @property
    def observation_bounds(self) -> Bounds:
        """Forwarded."""
        return self.env.observation_bounds

    @property
    def action_bounds(self) -> Bounds:
        """Forwarded."""
        return self.env.action_bounds

    @property
    def discrete_actions(self) -> bool:
        """Forwarded."""
        return self.env.discrete_actions

    @property
    def episode_length(self) -> int:
        """Forwarded."""
        return self.env.episode_length

    def default_params(self) -> Any:
        """Forwarded."""
        return self.env.default_params()

    @property
    def hierarchy(self):
        """Forwarded."""
        return self.env.hierarchy

    @property
    def workers(self):
        """Forwarded (a wrapper that moves the observation's dimensions must remap them)."""
        return self.env.workers

    @property
    def episode_metrics(self) -> tuple[str, ...]:
        """Forwarded."""
        return self.env.episode_metrics

    @property
    def unwrapped(self) -> Env:
        """The innermost env."""
        return self.env.unwrapped

    def reset(self, key: jax.Array, params: Any = None) -> State:
        return self.env.reset(key, params)

    def step(self, state: State, action: jax.Array) -> State:
        return self.env.step(state, action)

    def carry_over(self, old: State, new: State) -> State:
        return self.env.carry_over(old, new)

    def __getattr__(self, name: str):
        # Only reached for attributes the wrapper lacks (e.g. `dt`, `layout`, `mj_model`).
        if name == "env":
            raise AttributeError(name)
        return getattr(self.env, name)


class TimeLimit(Wrapper):
    """Ends episodes after `episode_length` steps, reported as truncation.

    Adds `info["steps"]` (int32 [], steps taken this episode) and `info["truncation"]`
    (float32 [], 1.0 only when the limit — not the task — ended the episode). `done` is 1.0 on
    either kind of end; termination is `done * (1 - truncation)`.
    """

    def __init__(self, env: Env, episode_length: int | None = None):
        super().__init__(env)
        length = env.episode_length if episode_length is None else episode_length
        if int(length) < 1:
            raise ValueError(f"episode_length must be >= 1, got {length!r}")
        self._length = int(length)

    @property
    def episode_length(self) -> int:
        """The limit this wrapper applies [steps]."""
        return self._length

    def reset(self, key: jax.Array, params: Any = None) -> State:
        state = self.env.reset(key, params)
        info = {**state.info, "steps": jnp.zeros((), jnp.int32), "truncation": jnp.zeros(())}
        return state.replace(info=info)

    def step(self, state: State, action: jax.Array) -> State:
        state = self.env.step(state, action)
        steps = state.info["steps"] + 1
        out_of_time = steps >= self._length
        truncation = jnp.where(out_of_time, 1.0 - state.done, 0.0)
        done = jnp.where(out_of_time, 1.0, state.done)
        return state.replace(done=done, info={**state.info, "steps": steps, "truncation": truncation})


class ObservationHistory(Wrapper):
    """Appends the wrapped env's observations of `lags` steps ago to every observation: memory
    for a policy whose env leaves some of its state out of the observation (frame stacking).

    `obs` becomes `[o_t, o_{t−lags[0]}, o_{t−lags[1]}, …]`, each `o` the wrapped env's
    float32 [n], so float32 [n · (1 + len(lags))]; before the episode's start the first
    observation stands in (`o_{t−L} = o_0` for `t < L`). The ring of the last `max(lags)`
    observations is `info["obs_history"]` float32 [max(lags), n] (row `k` is `o_{t−1−k}`).
    Goal dimensions keep their indices (the current observation comes first); a level's declared
    view of some dimensions also sees their past copies. It must sit inside
    `TimeLimit`/`AutoReset`, so a new episode starts a new history
    (`hrljax.make` puts it there for a Point env whose `PointConfig.obs_lags` is set).
    """

    def __init__(self, env: Env, lags: tuple[int, ...]):
        super().__init__(env)
        lags = tuple(int(lag) for lag in lags)
        if not lags or min(lags) < 1:
            raise ValueError(f"ObservationHistory: lags must be one or more steps >= 1, got {lags!r}")
        self.lags = lags
        self._rows = np.array([lag - 1 for lag in lags], np.int32)
        self._n = env.observation_bounds.size
        """Size of the wrapped env's observation."""

    @property
    def observation_bounds(self) -> Bounds:
        """The wrapped env's box, repeated once per lag."""
        inner = self.env.observation_bounds
        copies = 1 + len(self.lags)
        return Bounds(low=np.tile(inner.low, copies), high=np.tile(inner.high, copies))

    @property
    def hierarchy(self):
        """The wrapped env's, with each declared view extended by its dimensions' past copies."""
        h = self.env.hierarchy
        if h is None:
            return None

        def extend(view):
            if view is None:
                return None
            return tuple(view) + tuple(k * self._n + i for k in range(1, 1 + len(self.lags)) for i in view)

        return dataclasses.replace(h, manager_obs=extend(h.manager_obs), worker_obs=extend(h.worker_obs))

    def _stack(self, obs: jax.Array, history: jax.Array) -> jax.Array:
        return jnp.concatenate([obs, history[self._rows].reshape(-1)])

    def reset(self, key: jax.Array, params: Any = None) -> State:
        state = self.env.reset(key, params)
        history = jnp.broadcast_to(state.obs, (max(self.lags),) + state.obs.shape)
        return state.replace(obs=self._stack(state.obs, history), info={**state.info, "obs_history": history})

    def step(self, state: State, action: jax.Array) -> State:
        history = jnp.concatenate([state.obs[None, :self._n], state.info["obs_history"][:-1]])
        stepped = self.env.step(state.replace(obs=state.obs[:self._n]), action)
        return stepped.replace(obs=self._stack(stepped.obs, history),
                               info={**stepped.info, "obs_history": history})


BATCH_AXIS = ENV_AXIS
"""The `vmap` axis name `VmapWrapper` gives its batch, so the wrappers inside it can
reduce over the batch (`AutoReset` asks whether any env ended); `hrljax.batching.ENV_AXIS`."""


class AutoReset(Wrapper):
    """Starts a new episode, drawn from a fresh key, on the step after which `done` is 1.

    Keeps a per-env key in `info["rng"]` (split every step, so no key is used twice) and puts
    the true final observation of every step in `info["final_obs"]` (equal to `obs` unless the
    episode just ended), for bootstrapping truncated episodes. `reward`, `done`,
    `metrics` and `info["truncation"]` of the ending step are kept; `data`, `obs` and the
    remaining `info` come from the new episode, after the env's
    `carry_over` (what of its world goes on, e.g. the Panda's obstacle).
    The new episode uses the old one's `params`, so a sweep keeps its setting across resets.

    **The reset runs only on steps where some env ended.** With `batch_axis` set (`wrap`
    does, inside `VmapWrapper`), "some" means any env of the batch, and of every seed
    when the trainers' seed `vmap` is named `SEED_AXIS` (as in
    `hrljax.runner`): `any_over` gives an unbatched predicate, so
    `lax.cond` skips the reset and carry-over for the whole batch on the other steps (for the
    Panda, these compute the kinematics and capsule distances again). Batches whose episodes
    end together (fixed-length episodes, started together) then reset once per episode instead
    of every step. Under a further, unnamed `vmap`, or with `batch_axis=None`, the predicate
    is batched: the reset then runs every step (a `lax.cond` would lower to a select of both
    branches; without `batch_axis` there is none). The result is the same either way: envs
    that did not end keep their stepped state. The reset branch is one jitted call
    (`batched_once`), so each `vmap` batches it once: the same program,
    traced faster.
    """

    def __init__(self, env: Env, batch_axis: str | None = None):
        """`batch_axis`: the name of the `vmap` axis this wrapper runs under (`wrap` passes
        `BATCH_AXIS` when it batches), or `None` to decide per env."""
        super().__init__(env)
        self.batch_axis = batch_axis

    def reset(self, key: jax.Array, params: Any = None) -> State:
        key, rng = jax.random.split(key)
        state = self.env.reset(key, params)
        return state.replace(info={**state.info, "rng": rng, "final_obs": state.obs})

    def step(self, state: State, action: jax.Array) -> State:
        rng, reset_key = jax.random.split(state.info["rng"])
        stepped = self.env.step(state, action)
        done = stepped.done > 0
        # what a new episode replaces (`truncation` is the ending step's; `rng` and
        # `final_obs` are this wrapper's own, set below)
        kept = [k for k in stepped.info if k not in ("truncation", "rng", "final_obs")]

        def parts(s: State) -> tuple:
            return s.data, s.obs, {k: s.info[k] for k in kept}

        def restart() -> tuple:
            fresh = self.env.carry_over(stepped, self.env.reset(reset_key, state.params))

            def pick(new, old):
                return jnp.where(jnp.reshape(done, done.shape + (1,) * (new.ndim - done.ndim)), new, old)

            info = {k: jax.tree.map(pick, fresh.info[k], stepped.info[k]) if k in fresh.info else stepped.info[k]
                    for k in kept}
            return jax.tree.map(pick, fresh.data, stepped.data), pick(fresh.obs, stepped.obs), info

        if self.batch_axis is None:
            data, obs, info = restart()
        else:  # skip the reset when no env of the batch ended (an unbatched predicate: a real branch)
            any_done = any_over(done, (self.batch_axis, SEED_AXIS))
            data, obs, info = jax.lax.cond(any_done, batched_once(restart), lambda: parts(stepped))
        info = {**stepped.info, **info, "rng": rng, "final_obs": stepped.obs}
        return stepped.replace(data=data, obs=obs, info=info)


def env_mesh() -> jax.sharding.Mesh:
    """A 1-D mesh, axis `"envs"`, over every device JAX sees (all hosts' after
    `jax.distributed.initialize`; on CPU as many as `--xla_force_host_platform_device_count`)."""
    return jax.sharding.Mesh(np.array(jax.devices()), ("envs",))


def splits(batch_size: int) -> bool:
    """Whether a batch of `batch_size` envs is split over `env_mesh`: several devices
    that divide it."""
    n = env_mesh().devices.size
    return n > 1 and batch_size % n == 0


def shard_batch(tree: Any, batch_size: int) -> Any:
    """`tree` with every leaf whose leading axis is `batch_size` constrained to be split
    over `env_mesh` along that axis; a no-op unless `splits`. Under `jit` XLA then
    partitions the env computation (GSPMD)."""
    if not splits(batch_size):
        return tree
    sharding = jax.sharding.NamedSharding(env_mesh(), jax.sharding.PartitionSpec("envs"))

    def constrain(x):
        if jnp.ndim(x) >= 1 and x.shape[0] == batch_size:
            return jax.lax.with_sharding_constraint(x, sharding)
        return x

    return jax.tree.map(constrain, tree)


class VmapWrapper(Wrapper):
    """Runs `batch_size` envs side by side with `jax.vmap`, the batch sharded over devices.

    `reset(key, params)` takes one key (split into `batch_size`) or a batch of keys
    `[batch_size, 2]`-shaped; `params` are shared (unbatched) unless `batched_params` is
    set, in which case every leaf has a leading `[batch_size]` axis. `step` takes
    `action` float32 [batch_size, action_size]. With several devices whose number divides
    `batch_size` (and `shard` on), the state is split over them along the batch axis
    (`shard_batch`), so every agent's env batch runs on all local devices; with a batch
    the devices do not divide, a warning says so once and the batch is not split.
    """

    def __init__(self, env: Env, batch_size: int, batched_params: bool = False, shard: bool = True):
        super().__init__(env)
        if int(batch_size) < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size!r}")
        self.batch_size = int(batch_size)
        self.batched_params = batched_params
        # the C physics backend's one callback per step threads the whole batch over the cores
        # itself: split over XLA devices, it would be called once per device (docs/backends.md)
        self.shard = shard and getattr(env.unwrapped, "physics", "mjx") != "c"
        devices = len(jax.devices())
        if self.shard and devices > 1 and self.batch_size % devices:
            warnings.warn(f"VmapWrapper: batch_size={self.batch_size} is not a multiple of the {devices} "
                          "devices, so the env batch is not sharded", stacklevel=2)

    def _shard(self, state: State) -> State:
        return shard_batch(state, self.batch_size) if self.shard else state

    def reset(self, key: jax.Array, params: Any = None) -> State:
        typed = jax.dtypes.issubdtype(key.dtype, jax.dtypes.prng_key)
        single = key.ndim == (0 if typed else 1)
        keys = jax.random.split(key, self.batch_size) if single else key
        params = self.env.default_params() if params is None else params
        reset = jax.vmap(self.env.reset, in_axes=(0, 0 if self.batched_params else None), axis_name=BATCH_AXIS)
        return self._shard(reset(keys, params))

    def step(self, state: State, action: jax.Array) -> State:
        """One step of every env. With the batch split over devices, each device steps its own
        slice (`shard_map`): the batch-wide questions of the wrappers inside (AutoReset's "did
        any env end?") are then asked per device, with no collective between the devices on every
        step. Measured on the Panda at 1024 envs over 2 host devices: 7.34 → 6.4–6.7 ms per step
        (GSPMD's cross-device `pmax` made both devices wait for each other every step)."""
        vstep = jax.vmap(self.env.step, axis_name=BATCH_AXIS)
        if not (self.shard and splits(self.batch_size)):
            return self._shard(vstep(self._shard(state), action))
        split = jax.sharding.PartitionSpec("envs")
        specs = jax.tree.map(lambda _: split, state)  # every leaf is per env (params too, after reset)
        return shard_map(vstep, mesh=env_mesh(), in_specs=(specs, split), out_specs=specs, check_rep=False)(
            state, action)


def wrap(env: Env, episode_length: int | None = None, auto_reset: bool = True,
         batch_size: int | None = None) -> Env:
    """The standard training stack: `TimeLimit` → `AutoReset` (optional) → `VmapWrapper`.

    Args:
      env: a bare env from `hrljax.make`.
      episode_length: time limit [steps]; default the env's own (500 for the Point envs).
      auto_reset: restart finished episodes inside `step`.
      batch_size: if given, batch that many envs with `vmap`.
    """
    env = TimeLimit(env, episode_length)
    if auto_reset:
        env = AutoReset(env, batch_axis=None if batch_size is None else BATCH_AXIS)
    if batch_size is not None:
        env = VmapWrapper(env, batch_size)
    return env
