"""What every pipeline (`make train ENV=orchard`, `make train ENV=panda ALGO=hybrid`) shares:
typed training stages (`Stage`, `StageResult`) that are skipped when finished and resumed when
cut short, a result kept on disk with the inputs it came from (so a rerun skips what did not
change), timing a compiled evaluation, and what a result file records of how it was made.
Running stages side by side is `hrljax.pipelines.tasks`."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import pathlib
import subprocess
import sys
import time
import typing
from importlib.metadata import version

import jax
import numpy as np

from hrljax.agents.registry import agent
from hrljax.envs.overrides import parse_overrides
from hrljax.io.logging import code_fingerprint, jsonable, write_whole
from hrljax.io.runs import run_progress
from hrljax.runner import RunConfig, stop_requested, train
from hrljax.runtime import host_cpu

PATH_FIELDS = ("workers_dir",)
"""Agent-config fields that name a folder: equal when they name the same folder, however spelt
(`runs` from the repository root and its absolute path; a relative one resolves against the
working directory)."""


@dataclasses.dataclass(frozen=True)
class Stage:
    """One training run of a pipeline: `algo` with the agent config `agent` on `env` (its
    registered config with `env_overrides` applied), `seeds` seeds in one vmapped program, under
    `<runs_dir>/<env>/<algo>/`. For example:

        Stage("penalty 1,10", "panda_reach_avoid", "ddpg", DDPGConfig(total_steps=200_000), seeds=2,
              env_overrides={"p_o": 1.0, "p_s": 10.0}, runs_dir="runs/panda_penalties/po1_ps10")
    """

    name: str
    """Unique within its pipeline; names the stage in logs, tasks and result files."""
    env: str
    """Registered env name (`hrljax.registered()`)."""
    algo: str
    """Algorithm name (`hrljax.agents.registry.algorithms()`)."""
    agent: typing.Any
    """The algorithm's config (a frozen dataclass: `DDPGConfig`, `HDDPGConfig`, ...)."""
    seeds: int = 1
    """Seeds trained together, >= 1."""
    env_overrides: dict[str, typing.Any] = dataclasses.field(default_factory=dict)
    """Env config fields and their values (`{"p_o": 1.0}`), checked like `hrljax.make`'s
    keyword arguments; empty: the registered defaults."""
    runs_dir: str = "runs"
    """Root of the run directories."""

    def __post_init__(self):
        object.__setattr__(self, "env_overrides", dict(self.env_overrides))
        if not self.name:
            raise ValueError(f"Stage.name={self.name!r}: expected a non-empty string")
        if not (isinstance(self.seeds, int) and self.seeds >= 1):
            raise ValueError(f"Stage.seeds={self.seeds!r} ({self.name}): expected an integer >= 1")
        bad = [k for k in self.env_overrides if not isinstance(k, str) or not k or "=" in k]
        if bad:
            raise ValueError(f"Stage.env_overrides ({self.name}): keys {bad!r} are not env config field names")

    def run_config(self, resume: str | None = None, progress: bool = True) -> RunConfig:
        """The `hrljax.runner.RunConfig` that trains this stage (no evaluations during training);
        the one place where `env_overrides` become `KEY=VALUE` strings (`override_text`)."""
        return RunConfig(env=self.env, algo=self.algo, num_seeds=self.seeds, runs_dir=self.runs_dir, resume=resume,
                         eval_every=0, progress=progress,
                         env_overrides=tuple(override_text(k, v) for k, v in self.env_overrides.items()))


def override_text(key: str, value: typing.Any) -> str:
    """`KEY=VALUE` for `hrljax.runner.RunConfig.env_overrides`, read back to `value` by
    `parse_overrides`: `p_o=1` for 1.0, `observe_humans=true`, `reward=squared_du`."""
    if isinstance(value, float) and value.is_integer():
        text = str(int(value))
    elif isinstance(value, str):
        text = value
    else:
        text = json.dumps(value)
    if parse_overrides((f"{key}={text}",))[key] != value and isinstance(value, str):
        text = json.dumps(value)  # a string that reads as a number, boolean or null
    return f"{key}={text}"


@dataclasses.dataclass(frozen=True)
class StageResult:
    """What `run_stage` did with a `Stage`."""

    stage: Stage
    """The stage."""
    run_dir: pathlib.Path
    """Its run directory, `<runs_dir>/<env>/<algo>/<timestamp>/`, finished."""
    reused: bool
    """Whether a finished run was found on disk (nothing trained)."""
    seconds: float
    """Wall-clock of `run_stage` [s]."""

    def train_seconds(self) -> float:
        """The run's training wall-clock [s] from its `metrics.jsonl` (`run_seconds`), whichever
        call trained it; `seconds` when nothing was logged."""
        return run_seconds(self.run_dir, fallback=self.seconds)


class FoundRun(typing.NamedTuple):
    """A run on disk that is a stage's (`stage_run`)."""

    run_dir: pathlib.Path
    """The run directory."""
    finished: bool
    """Whether its newest checkpoint is its last chunk."""


def _same_config(saved, config, paths: tuple[str, ...] = PATH_FIELDS) -> bool:
    """Whether a saved config (a dict from `config.json`) is the dataclass `config`, field by
    field; a field the saved run predates counts as that field's default; the fields in `paths`
    compare as folders (`PATH_FIELDS`). Anything else (not a dataclass, or saved as
    something other than a dict) is compared whole."""
    now = jsonable(config)
    if not (dataclasses.is_dataclass(config) and isinstance(now, dict) and isinstance(saved, dict)):
        return saved == now
    defaults = jsonable({f.name: f.default for f in dataclasses.fields(config) if f.default is not dataclasses.MISSING})
    missing = object()

    def same(name, old, new) -> bool:
        if name in paths and isinstance(old, str) and isinstance(new, str):
            return pathlib.Path(old).resolve() == pathlib.Path(new).resolve()
        return old == new

    return all(same(k, saved.get(k, defaults.get(k, missing)), v) for k, v in now.items())


def _same_env(saved: dict, run: RunConfig) -> bool:
    """Whether a saved run trained on the env config that `run` resolves to now. A run that
    saved its env config (`config.json`'s `env`) is compared field by field (`_same_config`),
    so a changed registered default retrains it; an older run by its overrides alone."""
    if "env" not in saved:
        return parse_overrides(saved["run"].get("env_overrides", ())) == run.overrides()
    return _same_config(saved["env"], run.env_config())


def stage_run(stage: Stage) -> FoundRun | None:
    """The stage's run on disk: the newest run under `<runs_dir>/<env>/<algo>/` if it has a
    checkpoint and the same agent config, seeds and env config; None if there is none
    (`run_stage` trains it afresh)."""
    base = pathlib.Path(stage.runs_dir) / stage.env / stage.algo
    runs = sorted(p for p in base.glob("*") if (p / "checkpoints").is_dir() and any((p / "checkpoints").glob("[0-9]*")))
    if not runs:
        return None
    saved = json.loads((runs[-1] / "config.json").read_text())
    if not (_same_config(saved["agent"], stage.agent) and saved["run"]["num_seeds"] == stage.seeds
            and _same_env(saved, stage.run_config())):
        return None
    done, num_chunks = run_progress(runs[-1])
    return FoundRun(runs[-1], done >= num_chunks)


def trained_source(run_dir) -> str | None:
    """The `source_digest` of the code that last trained `run_dir` (the
    newest entry of its `config.json`'s `code`), or None for a run saved before runs recorded it."""
    history = json.loads((pathlib.Path(run_dir) / "config.json").read_text()).get("code")
    return history[-1].get("source") if isinstance(history, list) and history else None


def run_stage(stage: Stage, fresh: bool = False, progress: bool = True, log=print,
              tag: str = "pipeline") -> StageResult:
    """Trains `stage` with `hrljax.runner.train` under `<runs_dir>/<env>/<algo>/`.

    The newest run there is reused when it has the same agent config, seeds and env config: skipped
    if it finished, resumed from its newest checkpoint if it stopped part-way (`fresh`
    retrains). A SIGTERM during the stage saves it and exits the process with status 0 (later
    stages would otherwise each run one chunk and stop). `tag` prefixes the log lines.
    """
    t0 = time.perf_counter()
    where = f"[{tag}] {stage.env}/{stage.algo}"
    found = None if fresh else stage_run(stage)
    if found is not None and found.finished:
        log(f"{where}: finished run {found.run_dir} (skipping)")
        trained_by, now = trained_source(found.run_dir), code_fingerprint()["source"]
        if trained_by is not None and trained_by != now:
            log(f"{where}: note: that run was trained by other code (source {trained_by}, now {now}); "
                "--fresh retrains it")
        return StageResult(stage, found.run_dir, reused=True, seconds=time.perf_counter() - t0)
    resume = None if found is None else str(found.run_dir)
    if resume is not None:
        log(f"{where}: resuming {resume}")
    agent(stage.algo)  # fails early, naming the algo, if unknown
    run = stage.run_config(resume=resume, progress=progress)
    extra = f" ({' '.join(run.env_overrides)})" if run.env_overrides else ""
    log(f"{where}{extra}: training {stage.seeds} seed(s), {stage.agent.total_steps:,} steps each")
    run_dir = train(run, stage.agent, log=log)
    if stop_requested():  # SIGTERM: the stage saved its checkpoint; the pipeline stops here too
        log(f"[{tag}] stopped by SIGTERM after saving {run_dir}; run the same command again to resume")
        raise SystemExit(0)
    return StageResult(stage, pathlib.Path(run_dir), reused=False, seconds=time.perf_counter() - t0)


def kept_result(path: str | pathlib.Path, inputs: dict, compute: typing.Callable[[], typing.Any],
                fresh: bool = False, log=print, tag: str = "pipeline") -> typing.Any:
    """`compute()`, saved to `path` (JSON) together with `inputs`; when `path` already
    holds a result saved with equal `inputs` (and not `fresh`), that result is returned
    instead and `compute` is not called.

    This is how a pipeline run again (after a crash, or after it finished) skips the
    evaluations whose inputs did not change. `inputs` must be JSON and name everything the
    result depends on: each run it reads by `newest_checkpoint` (so a
    resumed or retrained run counts as new), and every setting. The code is added to them here
    (`code_fingerprint`), so a result computed by other code (an edited
    hrljax or MJCF file, another physics stack, other XLA flags) is computed again, never read back. The
    result must be JSON too (NaN allowed). The file is written to a temporary name and renamed,
    so a crash while writing leaves the previous file or none.
    """
    path = pathlib.Path(path)
    # tuples → lists, as they come back from the file
    plain = json.loads(json.dumps({**inputs, "code": code_fingerprint()}))
    if path.exists() and not fresh:
        try:
            saved = json.loads(path.read_text())
        except json.JSONDecodeError:
            saved = {}
        if saved.get("inputs") == plain:
            log(f"[{tag}] {path.stem}: saved result {path} (skipping)")
            return saved["result"]
    result = compute()
    write_whole(path, json.dumps({"inputs": plain, "result": result}, indent=1) + "\n")
    return result


def timed(fn, *args):
    """`(host result, seconds)` of `fn(*args)`, compiled first so the time is execution only."""
    compiled = fn.lower(*args).compile()
    t0 = time.perf_counter()
    out = jax.tree.map(np.asarray, jax.block_until_ready(compiled(*args)))
    return out, time.perf_counter() - t0


def run_seconds(run_dir, fallback: float = math.nan) -> float:
    """Training wall-clock [s] of a run, from its `metrics.jsonl`: the sum over chunks of
    `chunk_steps × num_seeds / env_steps_per_s` (every chunk's time, the first one's compile
    included; a resumed run adds up its parts). `fallback` when nothing was logged."""
    run_dir = pathlib.Path(run_dir)
    saved = json.loads((run_dir / "config.json").read_text())
    per_chunk = saved["agent"]["chunk_steps"] * saved["run"].get("num_seeds", 1)
    total = 0.0
    path = run_dir / "metrics.jsonl"
    rows = [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []
    for row in rows:
        rate = row.get("env_steps_per_s")
        if rate:
            total += per_chunk / rate
    return total if total > 0 else fallback


def provenance(module: str, argv: typing.Sequence[str] | None = None) -> dict:
    """What a result file records of how it was made: the `command` (`python -m <module>` and
    its arguments), the git `commit` of the checkout (None outside a git checkout), the `cpu`
    (`hrljax.runtime.host_cpu`: model and flags of note), `xla_flags`, the `versions`
    of the stack and `loadavg` (`os.getloadavg()`, 1, 5 and 15 minutes) when it started."""
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=pathlib.Path(__file__).resolve().parent,
                                capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        commit = None
    return {"command": " ".join(["python", "-m", module, *args]), "commit": commit, "cpu": host_cpu(),
            "xla_flags": os.environ.get("XLA_FLAGS", ""),
            "versions": {n: version(n) for n in ("jax", "jaxlib", "mujoco", "mujoco-mjx", "numpy")},
            "loadavg": list(os.getloadavg())}


def relative(path) -> str:
    """`path` relative to the working directory when it lies under it (so a result names its
    runs as `runs/...`), else as given."""
    path = pathlib.Path(path)
    try:
        return str(path.resolve().relative_to(pathlib.Path.cwd().resolve()))
    except ValueError:
        return str(path)


def written(out: str | pathlib.Path, runs_dir: str | pathlib.Path) -> str:
    """The closing lines of a pipeline: every file it wrote under `out`, and where the runs are."""
    out = pathlib.Path(out)
    files = sorted(p for p in out.rglob("*") if p.is_file())
    lines = [f"wrote {out}/:"] + [f"  {p.relative_to(out)}" for p in files]
    return "\n".join(lines + [f"training runs (checkpoints, metrics.jsonl, TensorBoard) under {runs_dir}/"])


