"""Trained runs rebuilt: a run directory's trainer and final state, and its greedy policy.

A run directory (`hrljax.runner.train`) is `<runs_dir>/<env>/<algo>/<name>/` with
`config.json` (`{"run": RunConfig, "agent": the agent's config}`) and `checkpoints/<chunk>/`
(the whole vmapped training state, orbax). A run trained with `--num-seeds N` holds N
instances; `load_run` returns them stacked on a leading axis, as they were trained. Finding runs
and reading their progress without loading them is `hrljax.io.runs`.

It lives with the agents, below evaluation, because an agent loads runs too: HDDPG and HPPO
freeze their pre-trained workers from them (`hrljax.agents.hrl.pretrained`).
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import typing
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

import hrljax
from hrljax.agents.common.replay import ReplayBuffer
from hrljax.agents.common.trainer import Trainer
from hrljax.agents.hrl.flat import from_flat, is_flat
from hrljax.agents.hrl.rollout import acts_on_observation, greedy_policy
from hrljax.agents.registry import agent
from hrljax.envs.base import Env
from hrljax.envs.overrides import parse_overrides
from hrljax.io.checkpoint import Checkpointer


class LoadedRun(NamedTuple):
    """A trained run, ready to evaluate."""

    run_dir: pathlib.Path
    """Where it was read from."""
    env_name: str
    """Registered env name."""
    algo: str
    """Registered algorithm name."""
    config: Any
    """The agent config it was trained with."""
    env: Env
    """The bare env (`hrljax.make(env_name, **the run's env_overrides)`)."""
    trainer: Trainer
    """`make_train(config, env)`."""
    state: Any
    """The final training state with a leading [num_seeds] axis (one instance per seed)."""
    step: int
    """The checkpoint's chunk index."""
    env_overrides: tuple[str, ...] = ()
    """The run's env overrides (`KEY=VALUE`, as `RunConfig.env_overrides`) that made `env`."""
    seed: int = 0
    """The run's `RunConfig.seed`: instance i trained from `split(PRNGKey(seed), instances)[i]`."""

    @property
    def instances(self) -> int:
        """Trained instances (seeds) in `state`."""
        return int(jax.tree.leaves(self.state)[0].shape[0])


def _typed(cls: type, values: dict) -> Any:
    """`cls(**values)` with JSON lists turned back into the tuples the fields declare and dicts
    into the configs they hold (a hierarchy's levels: the first of the field's declared config
    types that has every saved key)."""
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name in values:
            v = values[f.name]
            if isinstance(v, list) and "tuple" in str(hints.get(f.name, "")):
                v = tuple(v)
            elif isinstance(v, dict):
                kinds = [k for k in typing.get_args(hints[f.name]) or (hints[f.name],) if dataclasses.is_dataclass(k)]
                fits = [k for k in kinds if set(v) <= {g.name for g in dataclasses.fields(k)}]
                if fits:
                    v = _typed(fits[0], v)
            kwargs[f.name] = v
    return cls(**kwargs)


def agent_config(algo: str, values: dict) -> Any:
    """The agent config of `algo` that a run's `config.json` saved as `values`. A hierarchy saved
    in the flat form that predates the levels' own configs is converted field by field
    (`hrljax.agents.hrl.flat`), so the run trains, resumes and evaluates as it did."""
    config_cls, _ = agent(algo)
    if is_flat(config_cls, values):
        return from_flat(config_cls, values)
    return _typed(config_cls, values)


def saved_configs(run_dir: str | pathlib.Path) -> tuple[dict, Any]:
    """`(run, agent config)` of a run directory's `config.json`: the `RunConfig` fields as a dict
    (`algo`, `env`, `seed`, `num_seeds`, `env_overrides`, …) and the agent's config as its
    algorithm's config class (`agent_config`). FileNotFoundError when `run_dir` has no `config.json`."""
    path = pathlib.Path(run_dir) / "config.json"
    if not path.exists():
        raise FileNotFoundError(f"{path}: not a run directory (no config.json)")
    saved = json.loads(path.read_text())
    return saved["run"], agent_config(saved["run"]["algo"], saved["agent"])


def load_run(run_dir: str | pathlib.Path, step: int | None = None) -> LoadedRun:
    """Rebuilds the run in `run_dir` from its `config.json` and newest readable checkpoint, or
    checkpoint `step` (a chunk number under `checkpoints/`; an error names the saved ones),
    matched by leaf path: a run still loads after its env's state gained a field, see
    `hrljax.io.checkpoint.Checkpointer.restore`."""
    run_dir = pathlib.Path(run_dir)
    run, config = saved_configs(run_dir)
    make_train = agent(run["algo"])[1]
    env_overrides = tuple(run.get("env_overrides", ()))
    if run.get("physics") and not any(str(o).startswith("physics=") for o in env_overrides):
        env_overrides += (f"physics={run['physics']}",)  # the backend `--physics` chose
    env = hrljax.make(run["env"], **parse_overrides(env_overrides))
    trainer = make_train(config, env)
    keys = jax.random.split(jax.random.PRNGKey(run.get("seed", 0)), run.get("num_seeds", 1))
    # the structure only, from one instance's trace (vmap stacks every leaf on a leading axis):
    # compiling and running the init (a replay buffer per seed, env resets) cost ~20 s a run,
    # and its values are needed only for leaves the checkpoint lacks
    one = jax.eval_shape(trainer.init, keys[0])
    like = jax.tree.map(lambda s: jax.ShapeDtypeStruct((len(keys),) + s.shape, s.dtype), one)
    ckpt = Checkpointer(run_dir / "checkpoints")
    try:
        step, state = ckpt.restore(like, strict=False, initial=lambda: jax.jit(jax.vmap(trainer.init))(keys), step=step)
    finally:
        ckpt.close()
    # orbax hands back arrays committed to one device, which a program that splits the env batch
    # over several devices (`make sweep` on 2 cores) refuses; host arrays let each program place them
    state = jax.tree.map(np.asarray, state)
    return LoadedRun(run_dir, run["env"], run["algo"], config, env, trainer, state, step, env_overrides,
                     run.get("seed", 0))


def without_buffers(state: Any, batch_dims: int = 0) -> Any:
    """`state` with every replay buffer cut to its first slot: evaluation never reads them,
    and carrying 100k-transition buffers through a vmapped evaluation costs memory for nothing.
    `batch_dims` leading axes (e.g. 1 for a [num_seeds] stack) come before the capacity axis."""
    index = (slice(None),) * batch_dims + (slice(0, 1),)

    def cut(node):
        if isinstance(node, ReplayBuffer):
            return node.replace(data=jax.tree.map(lambda x: x[index], node.data))
        return node

    return jax.tree.map(cut, state, is_leaf=lambda n: isinstance(n, ReplayBuffer))


def seed_policy(loaded: LoadedRun):
    """The greedy policy of a loaded run's seeds, as
    `seeds_episode_metrics` takes it: `trainer.act` on the
    observation (flat agents, selectors deciding every step), else the hierarchy's
    `greedy_policy`, which carries its goal from step to step
    (HIRO, selectors with `segment_steps > 1`)."""
    trainer = loaded.trainer
    if acts_on_observation(trainer):
        return lambda params, obs, key: trainer.act(params, obs)
    return greedy_policy(trainer.levels, loaded.env.observation_size, int(loaded.state.goal.shape[-1]))


def first_instance(loaded: LoadedRun) -> Any:
    """The first seed's state of a loaded run, without replay buffers: what a frozen greedy
    policy needs (`loaded.trainer.act(first_instance(loaded), obs)`), as JAX arrays (a host
    array closed over by a traced policy cannot be indexed with a tracer)."""
    return jax.tree.map(lambda x: jnp.asarray(x[0]), without_buffers(loaded.state, batch_dims=1))
