"""What every pipeline (`make train ENV=orchard`, `make train ENV=panda ALGO=hybrid`) shares:
a training stage that is skipped when finished and resumed when cut short, a result kept on disk
with the inputs it came from (so a rerun skips what did not change), timing a compiled
evaluation, and running stages side by side."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import pathlib
import signal
import sys
import time
import typing

import jax
import numpy as np

from hrljax.io.logging import code_fingerprint, write_whole

PATH_FIELDS = ("workers_dir",)
"""Agent-config fields that name a folder: equal when they name the same folder, however spelt
(`runs` from the repository root and its absolute path; a relative one resolves against the
working directory)."""


def _same_config(saved, config, paths: tuple[str, ...] = PATH_FIELDS) -> bool:
    """Whether a saved config (a dict from `config.json`) is the dataclass `config`, field by
    field; a field the saved run predates counts as that field's default; the fields in `paths`
    compare as folders (`PATH_FIELDS`). Anything else (not a dataclass, or saved as
    something other than a dict) is compared whole."""
    from hrljax.io.logging import jsonable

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


def _same_env(saved: dict, env: str, env_overrides: tuple[str, ...]) -> bool:
    """Whether a saved run trained on the env config `env` with `env_overrides` resolves to
    now. A run that saved its env config (`config.json`'s `env`) is compared field by field
    (`_same_config`), so a changed registered default retrains it; an older run by its
    overrides alone."""
    from hrljax.envs.overrides import resolved_env_config

    if "env" not in saved:
        return tuple(saved["run"].get("env_overrides", ())) == tuple(env_overrides)
    return _same_config(saved["env"], resolved_env_config(env, env_overrides))


def stage_run(runs_dir: str, env: str, algo: str, seeds: int, agent_config,
              env_overrides: tuple[str, ...] = ()) -> tuple[pathlib.Path, bool] | None:
    """`(run directory, finished)` of the stage's run: the newest run under
    `<runs_dir>/<env>/<algo>/` if it has a checkpoint and the same agent config, seeds and env
    config; None if there is none (`run_stage` trains it afresh)."""
    from hrljax.io.runs import run_progress

    base = pathlib.Path(runs_dir) / env / algo
    runs = sorted(p for p in base.glob("*") if (p / "checkpoints").is_dir() and any((p / "checkpoints").glob("[0-9]*")))
    if not runs:
        return None
    saved = json.loads((runs[-1] / "config.json").read_text())
    if not (_same_config(saved["agent"], agent_config) and saved["run"]["num_seeds"] == seeds
            and _same_env(saved, env, env_overrides)):
        return None
    done, num_chunks = run_progress(runs[-1])
    return runs[-1], done >= num_chunks


def trained_source(run_dir) -> str | None:
    """The `source_digest` of the code that last trained `run_dir` (the
    newest entry of its `config.json`'s `code`), or None for a run saved before runs recorded it."""
    history = json.loads((pathlib.Path(run_dir) / "config.json").read_text()).get("code")
    return history[-1].get("source") if isinstance(history, list) and history else None


def run_stage(runs_dir: str, env: str, algo: str, seeds: int, agent_config, fresh: bool = False,
              progress: bool = True, log=print, tag: str = "pipeline",
              env_overrides: tuple[str, ...] = ()) -> pathlib.Path:
    """Trains one stage with `hrljax.runner.train` under `<runs_dir>/<env>/<algo>/`; returns
    its run directory.

    The newest run there is reused when it has the same agent config, seeds and env config: skipped
    if it finished, resumed from its newest checkpoint if it stopped part-way (`fresh`
    retrains). A SIGTERM during the stage saves it and exits the process with status 0 (later
    stages would otherwise each run one chunk and stop). `tag` prefixes the log lines.
    """
    from hrljax.agents.registry import agent
    from hrljax.runner import RunConfig, stop_requested, train

    found = None if fresh else stage_run(runs_dir, env, algo, seeds, agent_config, env_overrides)
    if found is not None and found[1]:
        log(f"[{tag}] {env}/{algo}: finished run {found[0]} (skipping)")
        trained_by = trained_source(found[0])
        if trained_by is not None and trained_by != code_fingerprint()["source"]:
            log(f"[{tag}] {env}/{algo}: note: that run was trained by other code (source {trained_by}, "
                f"now {code_fingerprint()['source']}); --fresh retrains it")
        return found[0]
    resume = None if found is None else str(found[0])
    if resume is not None:
        log(f"[{tag}] {env}/{algo}: resuming {resume}")
    agent(algo)  # fails early, naming the algo, if unknown
    extra = f" ({' '.join(env_overrides)})" if env_overrides else ""
    log(f"[{tag}] {env}/{algo}{extra}: training {seeds} seed(s), {agent_config.total_steps:,} steps each")
    run = RunConfig(env=env, algo=algo, num_seeds=seeds, runs_dir=runs_dir, resume=resume,
                    eval_every=0, progress=progress, env_overrides=tuple(env_overrides))
    run_dir = train(run, agent_config, log=log)
    if stop_requested():  # SIGTERM: the stage saved its checkpoint; the pipeline stops here too
        log(f"[{tag}] stopped by SIGTERM after saving {run_dir}; run the same command again to resume")
        raise SystemExit(0)
    return run_dir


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


class Task(typing.NamedTuple):
    """One unit of a pipeline for `run_tasks`: `fn(*args)` once every task named in
    `after` has finished. `fn` and `args` must be picklable (a module-level function and
    plain values) when the tasks run in child processes."""

    name: str
    """Unique; the key of its result and its time."""
    fn: typing.Callable
    """What to run; its return value is the task's result."""
    args: tuple = ()
    """Its arguments."""
    after: tuple[str, ...] = ()
    """Names of the tasks it needs finished first."""


def run_tasks(tasks: typing.Sequence[Task], jobs: int = 1, log=None, progress: bool = True,
              desc: str = "pipeline") -> tuple[dict, dict]:
    """Runs `tasks` respecting their `after`; returns `({name: result}, {name: seconds})`.

    A task starts once its dependencies are done, the earliest in the list first: with
    `jobs == 1` one after another in this process; with `jobs > 1` up to `jobs` at a time,
    each in a fresh process of the `spawn` start method (never a fork of this JAX process). On
    2 cores the gain is real because a training stage spends most of its time compiling (one
    thread) and its small batches keep the second core idle. One progress bar (`desc`) counts
    finished tasks and names the running ones; the tasks' own bars should be off. `log`
    (default `log_line`) gets a line per started and finished task. A failing task stops
    the pipeline with its name; finished tasks keep their results on disk, so a rerun resumes.
    The children end with this process, however it ends (`_stop_with_parent`).
    """
    from tqdm import tqdm

    log = log_line if log is None else log
    names = [t.name for t in tasks]
    unknown = sorted({a for t in tasks for a in t.after} - set(names))
    if len(set(names)) != len(names) or unknown:
        raise ValueError(f"tasks: duplicate names or unknown dependencies {unknown} in {names}")
    results, seconds = {}, {}
    bar = tqdm(total=len(tasks), unit="task", desc=desc, disable=not progress, dynamic_ncols=True)
    try:
        pending = list(tasks)
        if jobs <= 1:
            while pending:
                t = _ready(pending, results, running=0)[0]
                pending.remove(t)
                bar.set_postfix_str(t.name)
                results[t.name], seconds[t.name] = _call(t.fn, t.args)
                log(f"[tasks] finished {t.name} in {seconds[t.name]:.0f} s")
                bar.update(1)
            return results, seconds
        import concurrent.futures as cf
        import multiprocessing

        running = {}
        with cf.ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"),
                                    initializer=_stop_with_parent, initargs=(os.getpid(),)) as pool:
            while pending or running:
                for t in _ready(pending, results, len(running))[:jobs - len(running)]:
                    pending.remove(t)
                    running[pool.submit(_timed_call, t.fn, t.args)] = t
                    log(f"[tasks] started {t.name}")
                bar.set_postfix_str(", ".join(t.name for t in running.values()))
                done, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
                for future in done:
                    t = running.pop(future)
                    try:
                        results[t.name], seconds[t.name] = future.result()
                    except BaseException as err:
                        raise RuntimeError(f"task {t.name!r} failed: {type(err).__name__}: {err}") from err
                    log(f"[tasks] finished {t.name} in {seconds[t.name]:.0f} s")
                    bar.update(1)
        return results, seconds
    finally:
        bar.close()


def log_line(msg: str) -> None:
    """A log line on stderr that leaves the pipeline's progress bar whole (`tqdm.write`)."""
    from tqdm import tqdm

    tqdm.write(msg, file=sys.stderr)


def provenance(module: str, argv: typing.Sequence[str] | None = None) -> dict:
    """What a result file records of how it was made: the `command` (`python -m <module>` and
    its arguments), the git `commit` of the checkout (None outside a git checkout), the `cpu`
    (`hrljax.runtime.host_cpu`: model and flags of note), `xla_flags`, the `versions`
    of the stack and `loadavg` (`os.getloadavg()`, 1, 5 and 15 minutes) when it started."""
    import subprocess
    from importlib.metadata import version

    from hrljax.runtime import host_cpu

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


_PARENT: int | None = None
"""In a child of `run_tasks`: the pipeline's pid (`_stop_with_parent`)."""


def _orphaned() -> bool:
    """Whether this is a child of `run_tasks` whose pipeline has died."""
    return _PARENT is not None and os.getppid() != _PARENT


def _stop_with_parent(parent: int) -> None:
    """Initializer of `run_tasks`' child processes: a daemon thread (`_watch_parent`)
    sends the child SIGTERM once the pipeline's process has died, however it died. Without it, a
    pipeline killed by `kill` or SIGKILL left its children training on, orphaned, for the rest
    of their stages, and a rerun resumed those same run directories beside them. With it, a
    training child saves its chunk and exits (`hrljax.runner.train`'s SIGTERM handling) and
    any other task ends at once; either way its process then exits (`_timed_call`).

    Why a thread that polls and not the kernel's `prctl(PR_SET_PDEATHSIG)`: an earlier version used
    the prctl, and on a CI machine (and once in a dozen runs on the development machine) the child
    outlived its SIGKILLed parent (`tests/test_stages.py`); the cause was not found. A child's
    parent pid changes when its parent dies, on every POSIX system, so the poll needs nothing of
    the kernel or sandbox beyond that; it costs a wake-up every half second."""
    import threading

    global _PARENT
    _PARENT = parent
    threading.Thread(target=_watch_parent, name="watch-pipeline", daemon=True).start()


def _watch_parent(period: float = 0.5) -> None:
    """Checks every `period` seconds whether the pipeline has died (`_orphaned`); then
    sends this process SIGTERM once and returns."""
    while not _orphaned():
        time.sleep(period)
    os.kill(os.getpid(), signal.SIGTERM)


def _ready(pending: list, results: dict, running: int) -> list:
    """The pending tasks whose dependencies have finished, in list order; refuses a set that can
    never start (nothing ready and nothing running that could unblock it)."""
    ready = [t for t in pending if all(a in results for a in t.after)]
    if pending and not ready and not running:
        raise ValueError(f"tasks {[t.name for t in pending]} wait on each other")
    return ready


def _call(fn, args) -> tuple[typing.Any, float]:
    """`(fn(*args), seconds)`."""
    t0 = time.perf_counter()
    return fn(*args), time.perf_counter() - t0


def _timed_call(fn, args) -> tuple[typing.Any, float]:
    """`_call` in a child process, with the persistent compilation cache on. A task that
    ends after the pipeline died (a training stage saves on the SIGTERM of
    `_stop_with_parent`) ends its process too: the pool would wait for work forever."""
    from hrljax.io.cache import enable_compilation_cache

    enable_compilation_cache()
    try:
        return _call(fn, args)
    finally:
        if _orphaned():
            os._exit(0)
