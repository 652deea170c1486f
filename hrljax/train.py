"""`python -m hrljax.train --env point_maze --algo td3 [--field value ...]` (`make train`).

The CLI reads two frozen dataclasses with `tyro`: `RunConfig` (what to run, where, how
often to checkpoint and evaluate) and the algorithm's own config (e.g.
`hrljax.agents.td3.TD3Config`), whose fields appear as flags (`--actor-lr 3e-4`).
`make train ENV=… ALGO=… ARGS="…"` calls exactly this, so both build the same objects.

The host loop only moves between compiled chunks of the run (`Trainer`):
after each chunk it logs `metrics.jsonl` and TensorBoard, updates the progress bar, evaluates
every `eval_every` chunks and checkpoints every `checkpoint_every` chunks (and at the end).
`--num-seeds N` trains N seeds in one program with `vmap`. SIGTERM finishes the current
chunk, saves a checkpoint and exits 0; `--resume RUN_DIR` (or `latest`) continues a run from
its newest readable checkpoint and fails (exit 1) if none can be read.

Multi-device and multi-host: with several devices (on CPU:
`XLA_FLAGS=--xla_force_host_platform_device_count=<cores>`) every agent's env batch is sharded
over them along the batch axis (`hrljax.envs.wrappers.VmapWrapper`; `num_envs` must be
a multiple of the device count, else a warning says the batch stays whole) and XLA partitions
the rest (GSPMD). Measured on 2 cores (`benchmarks/compile.json`): PPO gains from 2 host
devices, the off-policy agents lose (their small update steps are replicated), so keep those on
one device. For several hosts, call
`jax.distributed.initialize(coordinator_address, num_processes, process_id)` before anything
else touches JAX and run the same command on every host: `jax.devices()` then lists every
host's devices and the env batch is split over all of them.

Exit codes: 0 done (or stopped by SIGTERM after saving), 1 a resume found no readable
checkpoint, 2 a bad value (the message names the field, the value and what was expected).
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import math
import pathlib
import signal
import sys
import time
import typing
from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np
import tyro

import hrljax
from hrljax.agents.common.acting import evaluate_trainer
from hrljax.agents.registry import agent, algorithms
from hrljax.batching import SEED_AXIS
from hrljax.envs import make_config, train_defaults
from hrljax.io.cache import enable_compilation_cache
from hrljax.io.checkpoint import Checkpointer, NoReadableCheckpoint
from hrljax.io.logging import RunLogger, code_history

EnvName = Literal[tuple(hrljax.registered())]  # type: ignore[valid-type]
"""Every registered env name: `--help` lists them as the choices of `--env`."""
AlgoName = Literal[tuple(algorithms())]  # type: ignore[valid-type]
"""Every algorithm name: `--help` lists them as the choices of `--algo`."""


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """What to train and where its records go."""

    env: EnvName = "point_maze"
    """The env to train on; `--env NAME --help` lists its override fields."""
    algo: AlgoName = "td3"
    """The algorithm; its hyperparameters appear under "agent options"."""
    seed: int = 0
    """Seed of the first run; seed i of `num_seeds` uses `split(PRNGKey(seed), num_seeds)[i]`."""
    num_seeds: int = 1
    """Independent seeds trained together in one vmapped program."""
    runs_dir: str = "runs"
    """Root of run directories: `<runs_dir>/<env>/<algo>/<timestamp>/`."""
    resume: str | None = None
    """A run directory to continue, or `latest` for the newest one of this env and algo."""
    checkpoint_every: int = 10
    """Chunks between checkpoints (the last chunk is always checkpointed)."""
    max_checkpoints: int = 3
    """Checkpoints kept on disk."""
    eval_every: int = 5
    """Chunks between deterministic evaluations (0: never)."""
    eval_episodes: int = 10
    """Episodes per evaluation (per seed)."""
    progress: bool = True
    """Draw the console progress bar."""
    env_overrides: tuple[str, ...] = ()
    """Env config overrides as `KEY=VALUE` (`--env-overrides p_o=1 p_s=10`; values are read
    as JSON numbers/booleans, else as strings), checked like `hrljax.make`'s keyword arguments."""

    def make_env(self):
        """The bare env this run trains on: `hrljax.make(env, **env_overrides)`."""
        return hrljax.make(self.env, **parse_overrides(self.env_overrides))

    def env_config(self):
        """The env's resolved config: the registered defaults with `env_overrides` applied."""
        return resolved_env_config(self.env, self.env_overrides)

    def __post_init__(self):
        object.__setattr__(self, "env_overrides", tuple(self.env_overrides))
        if self.algo not in algorithms():
            raise ValueError(f"algo={self.algo!r}: expected one of {', '.join(algorithms())}")
        if self.env not in hrljax.registered():
            raise ValueError(f"env={self.env!r}: expected one of {', '.join(hrljax.registered())}")
        for name in ("num_seeds", "checkpoint_every", "max_checkpoints", "eval_episodes"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}={getattr(self, name)!r}: expected an integer >= 1")
        if self.eval_every < 0:
            raise ValueError(f"eval_every={self.eval_every!r}: expected an integer >= 0")
        self.env_config()  # names a bad override now


def parse_overrides(items) -> dict:
    """`("p_o=1", "tau_o=0.05")` → `{"p_o": 1, "tau_o": 0.05}` (see `RunConfig.env_overrides`)."""
    out = {}
    for item in items:
        key, sep, value = str(item).partition("=")
        if not sep or not key:
            raise ValueError(f"env override {item!r}: expected KEY=VALUE")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def resolved_env_config(env: str, env_overrides) -> object:
    """The config `env` trains on: its registered defaults with `env_overrides`
    (`KEY=VALUE` strings, `parse_overrides`) applied; ValueError naming a bad one."""
    return make_config(env, **parse_overrides(env_overrides))


def parse(argv: list[str] | None = None):
    """`(RunConfig, agent config)` from command-line `argv`; raises ValueError on bad values."""
    argv = list(sys.argv[1:] if argv is None else argv)
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--algo", default=RunConfig.algo)
    pre.add_argument("--env", default=RunConfig.env)
    known, _ = pre.parse_known_args(argv)
    config_cls, _ = agent(known.algo)
    # the env's registered settings for this algorithm, if any, replace the generic defaults
    defaults = train_defaults(known.env, known.algo) if known.env in hrljax.registered() else {}

    Args = dataclasses.make_dataclass("Args", [("run", RunConfig), ("agent", config_cls)], frozen=True)
    args = tyro.cli(tyro.conf.OmitArgPrefixes[Args], args=argv,
                    default=Args(run=RunConfig(env=known.env, algo=known.algo), agent=config_cls(**defaults)),
                    description=help_description(known.env), prog="python -m hrljax.train")
    return args.run, args.agent


def help_description(env: str) -> str:
    """The text above `--help`'s options: what the command does and, for a registered `env`,
    every field `--env-overrides` accepts with its type, default and docstring."""
    head = ("Train one agent on one env (make train ENV=... ALGO=...): a run directory under "
            "--runs-dir with config.json, metrics.jsonl, TensorBoard logs and checkpoints.")
    if env not in hrljax.registered():
        return head
    config = make_config(env)
    hints = typing.get_type_hints(type(config))
    docs = _field_docs(type(config))
    lines = [head, "", f"Env overrides for {env} (--env-overrides KEY=VALUE ...):"]
    for field in dataclasses.fields(config):
        kind = getattr(hints[field.name], "__name__", str(hints[field.name]))
        doc = docs.get(field.name, "")
        lines.append(f"  {field.name} ({kind}, default {getattr(config, field.name)!r}): {doc}")
    return "\n".join(lines)


def _field_docs(cls: type) -> dict[str, str]:
    """`{field: first sentence of its docstring}` for a dataclass (tyro's own docstring reader)."""
    out = {}
    for field in dataclasses.fields(cls):
        doc = tyro._docstrings.get_field_docstring(cls, field.name, ()) or ""
        out[field.name] = " ".join(doc.split()).split(". ")[0].rstrip(".")
    return out


def _run_dir(run: RunConfig) -> pathlib.Path:
    base = pathlib.Path(run.runs_dir) / run.env / run.algo
    if run.resume is None:
        return base / datetime.datetime.now().strftime("%Y%m%d-%H%M%S-%f")
    if run.resume == "latest":
        runs = sorted(p for p in base.glob("*") if (p / "checkpoints").is_dir())
        if not runs:
            raise NoReadableCheckpoint(f"--resume latest: no run with checkpoints under {base}")
        return runs[-1]
    return pathlib.Path(run.resume)


def _stable_jit(fn, state):
    """`jax.jit(fn)` for `fn(state) -> (state, metrics)`; with several devices its output
    state keeps the input's shardings, so the second chunk does not compile again for the
    shardings GSPMD picked in the first."""
    if len(jax.devices()) == 1:
        return jax.jit(fn)
    return jax.jit(fn, out_shardings=(jax.tree.map(lambda x: x.sharding, state), None))


class _Stop:
    """Set by SIGTERM; the loop saves and exits after the chunk in flight."""

    requested = False

    @classmethod
    def handler(cls, signum, frame):
        cls.requested = True


def stop_requested() -> bool:
    """Whether a SIGTERM arrived during `train` in this process (a pipeline then stops too)."""
    return _Stop.requested


def train(run: RunConfig, agent_config, log=print) -> pathlib.Path:
    """Runs (or resumes) one training run; returns its directory."""
    enable_compilation_cache()
    env = run.make_env()
    _, make_train = agent(run.algo)
    trainer = make_train(agent_config, env)
    keys = jax.random.split(jax.random.PRNGKey(run.seed), run.num_seeds)
    init = jax.jit(jax.vmap(trainer.init))

    def eval_returns(state, key):
        return evaluate_trainer(trainer, env, state, key, run.eval_episodes).returns.mean()

    evaluate_all = jax.jit(jax.vmap(eval_returns))

    run_dir = _run_dir(run)
    ckpt = Checkpointer(run_dir / "checkpoints", run.max_checkpoints)
    state = init(keys)
    # the named seed axis lets rare branches (resets, PPO updates) stay branches: hrljax.batching
    chunk = _stable_jit(jax.vmap(trainer.chunk, axis_name=SEED_AXIS), state)
    start = 0
    if run.resume is not None:
        start, state = ckpt.restore(state, log=log)
        log(f"resumed {run_dir} at chunk {start}/{trainer.num_chunks}")
    chunk_steps = agent_config.chunk_steps
    logger = RunLogger(run_dir, trainer.num_chunks * chunk_steps, start * chunk_steps, run.progress)
    logger.write_config(run=run, agent=agent_config, env=run.env_config(), code=code_history(run_dir, start))
    previous = signal.signal(signal.SIGTERM, _Stop.handler)
    previous_updates = float(np.mean(np.asarray(getattr(state, "updates", 0))))
    try:
        for i in range(start, trainer.num_chunks):
            t0 = time.perf_counter()
            state, metrics = chunk(state)
            metrics = jax.tree.map(lambda x: np.asarray(x), metrics)
            seconds = time.perf_counter() - t0
            scalars = {k: float(np.nanmean(v)) if np.isfinite(v).any() else math.nan for k, v in metrics.items()}
            scalars["env_steps_per_s"] = chunk_steps * run.num_seeds / seconds
            if "updates" in scalars:
                scalars["updates_per_s"] = (scalars["updates"] - previous_updates) / seconds
                previous_updates = scalars["updates"]
            last = i + 1 == trainer.num_chunks
            if run.eval_every and ((i + 1) % run.eval_every == 0 or last):
                eval_keys = jax.vmap(jax.random.fold_in, (None, 0))(jax.random.PRNGKey(run.seed + 1), jnp.arange(run.num_seeds) + i)
                scalars["eval_return"] = float(np.mean(evaluate_all(state, eval_keys)))
            logger.log((i + 1) * chunk_steps, scalars)
            if (i + 1) % run.checkpoint_every == 0 or last or _Stop.requested:
                ckpt.save(i + 1, state)
            if _Stop.requested:
                log(f"SIGTERM: saved chunk {i + 1} in {run_dir / 'checkpoints'}; exiting")
                break
    finally:
        signal.signal(signal.SIGTERM, previous)
        logger.close()
        ckpt.close()
    return run_dir


def main(argv: list[str] | None = None) -> int:
    """CLI entry; returns the process exit code."""
    try:
        run, agent_config = parse(argv)
        train(run, agent_config, log=lambda msg: print(msg, file=sys.stderr))
    except NoReadableCheckpoint as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
