"""One training run, the library's one path: `train(RunConfig, agent_config) -> run directory`.

Every run goes through `train`: the CLI (`hrljax.train`), the pipelines (`hrljax.pipelines`) and
the `experiments/` scripts that train. It builds the env and the agent's `Trainer`, vmaps it over
`num_seeds`, and moves only between compiled chunks: after each chunk it logs
`metrics.jsonl` and TensorBoard, updates the progress bar, evaluates every `eval_every` chunks and
checkpoints every `checkpoint_every` chunks (and at the end). A `Monitor` passed to `train` sees
the state after each chunk, may add values to its `metrics.jsonl` row and may end the run (then
checkpointed). SIGTERM finishes the current chunk, saves a checkpoint and returns;
`RunConfig.resume` continues a run from its newest readable checkpoint (`NoReadableCheckpoint`
if none can be read).

Multi-device and multi-host: with several devices (on CPU:
`XLA_FLAGS=--xla_force_host_platform_device_count=<cores>`) every agent's env batch is sharded
over them along the batch axis (`hrljax.envs.wrappers.VmapWrapper`; `num_envs` must be
a multiple of the device count, else a warning says the batch stays whole) and XLA partitions
the rest (GSPMD). Measured on 2 cores (`benchmarks/compile/result.json`): PPO gains from 2 host
devices, the off-policy agents lose (their small update steps are replicated), so keep those on
one device. For several hosts, call
`jax.distributed.initialize(coordinator_address, num_processes, process_id)` before anything
else touches JAX and run the same command on every host: `jax.devices()` then lists every
host's devices and the env batch is split over all of them.

Run directories, checkpoints, manifests, the lock, resume and fallback: `docs/runs.md`.
"""

from __future__ import annotations

import dataclasses
import datetime
import math
import pathlib
import signal
import time
from collections.abc import Callable
from typing import Any, Literal

import jax
import jax.numpy as jnp
import numpy as np

import hrljax
from hrljax.agents.common.acting import evaluate_trainer
from hrljax.agents.registry import agent, algorithms
from hrljax.batching import SEED_AXIS
from hrljax.envs import make_config
from hrljax.envs.overrides import parse_overrides
from hrljax.io.cache import enable_compilation_cache
from hrljax.io.checkpoint import Checkpointer, NoReadableCheckpoint
from hrljax.io.lock import RunLock
from hrljax.io.logging import RunLogger, code_history
from hrljax.validation import validate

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
    """The algorithm; `--algo NAME --help` lists its hyperparameters (a hierarchy's under `--worker.*`,
    `--manager.*` or `--learner.*`)."""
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
    verbose: bool = False
    """Print the full traceback of each unreadable checkpoint (else one line each)."""
    env_overrides: tuple[str, ...] = ()
    """Env config overrides as `KEY=VALUE` (`--env-overrides p_o=1 p_s=10`; values are read
    as JSON numbers/booleans, else as strings), checked like `hrljax.make`'s keyword arguments."""

    physics: Literal["c", "mjx", "auto"] | None = None
    """Physics backend of an MJCF env: `c` (the MuJoCo C library), `mjx` or `auto` (C on a CPU,
    MJX on GPU/TPU); unset, the env's own setting (`HRLJAX_PHYSICS` if set, else `mjx`). The same
    as `--env-overrides physics=...`; see docs/backends.md."""

    def overrides(self) -> dict:
        """The env config overrides: `env_overrides` parsed, with `physics` added when it is set."""
        out = parse_overrides(self.env_overrides)
        if self.physics is not None:
            if out.get("physics", self.physics) != self.physics:
                raise ValueError(f"physics={self.physics!r} and env override physics={out['physics']!r} "
                                 "disagree; give one of them")
            out["physics"] = self.physics
        return out

    def make_env(self):
        """The bare env this run trains on: `hrljax.make(env, **overrides())`."""
        return hrljax.make(self.env, **self.overrides())

    def env_config(self):
        """The env's resolved config: the registered defaults with `overrides()` applied."""
        return make_config(self.env, **self.overrides())

    def __post_init__(self):
        object.__setattr__(self, "env_overrides", tuple(self.env_overrides))
        validate(self)  # types and each field's range (hrljax.validation)
        if self.algo not in algorithms():
            raise ValueError(f"algo={self.algo!r}: expected one of {', '.join(algorithms())}")
        if self.env not in hrljax.registered():
            raise ValueError(f"env={self.env!r}: expected one of {', '.join(hrljax.registered())}")
        for name in ("num_seeds", "checkpoint_every", "max_checkpoints", "eval_episodes"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}={getattr(self, name)!r}: expected an integer >= 1")
        if self.physics not in (None, "c", "mjx", "auto"):
            raise ValueError(f"physics={self.physics!r}: expected one of c, mjx, auto")
        if self.eval_every < 0:
            raise ValueError(f"eval_every={self.eval_every!r}: expected an integer >= 0")
        self.env_config()  # names a bad override now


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


Monitor = Callable[[Any, dict], bool]
"""`monitor(state, row) -> stop`, called on the host after every chunk: `state` is the vmapped
training state (leading axis [num_seeds]), `row` the `metrics.jsonl` row about to be written
(`steps`, the scalars, `per_seed`: each metric's list of num_seeds floats). It may add scalars or
`per_seed` lists to `row`, which are logged with it; returning True ends the run after this
chunk, checkpointed (a stopping rule such as every seed's windowed return reaching a threshold)."""


def _row(metrics: dict, seconds: float, chunk_steps: int, num_seeds: int, previous_updates: float) -> dict:
    """The logged values of one chunk: each metric's mean over seeds (NaN-skipping), the
    throughput, and `per_seed` (each metric's value per seed, NaN where a seed has none)."""
    row = {k: float(np.nanmean(v)) if np.isfinite(v).any() else math.nan for k, v in metrics.items()}
    metrics = {k: v if v.ndim == 1 else v.reshape(num_seeds, -1).mean(axis=1) for k, v in metrics.items()}
    row["env_steps_per_s"] = chunk_steps * num_seeds / seconds
    if "updates" in row:
        row["updates_per_s"] = (row["updates"] - previous_updates) / seconds
    row["per_seed"] = {k: [float(x) for x in v] for k, v in metrics.items()}
    return row


# 63 lines: the host loop reads top to bottom as one run's life (build, restore, chunks, save); split, its state would travel between helpers
def train(run: RunConfig, agent_config, log=print, monitor: Monitor | None = None) -> pathlib.Path:
    """Runs (or resumes) one training run of `run.algo` with `agent_config` (that algorithm's config
    class) on `run.env`; returns its directory. `log(message)` receives the one-line notes;
    `monitor` (`Monitor`) sees the state after every chunk and may add to its row or end the run."""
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
    lock = RunLock(run_dir, log=log)  # a second process on this run is refused (hrljax.io.lock)
    ckpt = Checkpointer(run_dir / "checkpoints", run.max_checkpoints)
    state = init(keys)
    # the named seed axis lets rare branches (resets, PPO updates) stay branches: hrljax.batching
    chunk = _stable_jit(jax.vmap(trainer.chunk, axis_name=SEED_AXIS), state)
    start = 0
    if run.resume is not None:
        try:  # an unreadable checkpoint is set aside, so this run saves that step anew
            start, state = ckpt.restore(state, log=log, move_aside=True, verbose=run.verbose)
        except BaseException:
            lock.release()
            raise
        log(f"resumed {run_dir} at chunk {start}/{trainer.num_chunks}")
    chunk_steps = agent_config.chunk_steps
    logger = RunLogger(run_dir, trainer.num_chunks * chunk_steps, start * chunk_steps, run.progress, log=log)
    logger.write_config(run=run, agent=agent_config, env=run.env_config(), code=code_history(run_dir, start))
    previous = signal.signal(signal.SIGTERM, _Stop.handler)
    previous_updates = float(np.mean(np.asarray(getattr(state, "updates", 0))))
    try:
        for i in range(start, trainer.num_chunks):
            t0 = time.perf_counter()
            state, metrics = chunk(state)
            metrics = jax.tree.map(lambda x: np.asarray(x), metrics)
            row = _row(metrics, time.perf_counter() - t0, chunk_steps, run.num_seeds, previous_updates)
            previous_updates = row.get("updates", previous_updates)
            last = i + 1 == trainer.num_chunks
            if run.eval_every and ((i + 1) % run.eval_every == 0 or last):
                eval_keys = jax.vmap(jax.random.fold_in, (None, 0))(jax.random.PRNGKey(run.seed + 1), jnp.arange(run.num_seeds) + i)
                row["eval_return"] = float(np.mean(evaluate_all(state, eval_keys)))
            stop = bool(monitor(state, row)) if monitor is not None else False
            per_seed = row.pop("per_seed")
            logger.log((i + 1) * chunk_steps, row, per_seed)
            if (i + 1) % run.checkpoint_every == 0 or last or stop or _Stop.requested:
                ckpt.save(i + 1, state)
            if stop:
                log(f"stopped by its monitor after chunk {i + 1}/{trainer.num_chunks}; saved in {run_dir / 'checkpoints'}")
                break
            if _Stop.requested:
                log(f"SIGTERM: saved chunk {i + 1} in {run_dir / 'checkpoints'}; exiting")
                break
    finally:
        signal.signal(signal.SIGTERM, previous)
        logger.close()
        ckpt.close()
        lock.release()
    return run_dir
