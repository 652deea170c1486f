"""Running a pipeline's tasks (trainings, evaluations, a video) side by side as their inputs
allow: each in this process one after another, or each in a fresh child process that ends with
the pipeline however the pipeline ends."""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import signal
import sys
import threading
import time
import typing

from tqdm import tqdm

from hrljax.io.cache import enable_compilation_cache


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
    log = log_line if log is None else log
    names = [t.name for t in tasks]
    unknown = sorted({a for t in tasks for a in t.after} - set(names))
    if len(set(names)) != len(names) or unknown:
        raise ValueError(f"tasks: duplicate names or unknown dependencies {unknown} in {names}")
    bar = tqdm(total=len(tasks), unit="task", desc=desc, disable=not progress, dynamic_ncols=True)
    try:
        if jobs <= 1:
            return _run_here(list(tasks), bar, log)
        return _run_in_children(list(tasks), jobs, bar, log)
    finally:
        bar.close()


def _run_here(pending: list[Task], bar, log) -> tuple[dict, dict]:
    """`run_tasks` with one job: every task in this process, in dependency order."""
    results, seconds = {}, {}
    while pending:
        t = _ready(pending, results, running=0)[0]
        pending.remove(t)
        bar.set_postfix_str(t.name)
        results[t.name], seconds[t.name] = _call(t.fn, t.args)
        log(f"[tasks] finished {t.name} in {seconds[t.name]:.0f} s")
        bar.update(1)
    return results, seconds


def _run_in_children(pending: list[Task], jobs: int, bar, log) -> tuple[dict, dict]:
    """`run_tasks` with `jobs > 1`: up to `jobs` tasks at a time, each in a spawned child."""
    results, seconds, running = {}, {}, {}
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


def log_line(msg: str) -> None:
    """A log line on stderr that leaves the pipeline's progress bar whole (`tqdm.write`)."""
    tqdm.write(msg, file=sys.stderr)


_PARENT: int | None = None
"""In a child of `run_tasks`: the pipeline's pid (`_stop_with_parent`)."""


def _orphaned() -> bool:
    """Whether this is a child of `run_tasks` whose pipeline has died."""
    return _PARENT is not None and os.getppid() != _PARENT


def _stop_with_parent(parent: int) -> None:
    """Initializer of `run_tasks`' child processes: a daemon thread (`_watch_parent`)
    sends the child SIGTERM once the pipeline's process has died, however it died. Without it, a
    pipeline killed by `kill` or SIGKILL would leave its children training on, orphaned, for the
    rest of their stages, and a rerun would resume those same run directories beside them. With it, a
    training child saves its chunk and exits (`hrljax.runner.train`'s SIGTERM handling) and
    any other task ends at once; either way its process then exits (`_timed_call`).

    Why a thread that polls and not the kernel's `prctl(PR_SET_PDEATHSIG)`: with the prctl, a child
    outlived its SIGKILLed parent on a CI machine (and about once in a dozen runs on a development
    machine; `tests/test_stages.py`). A child's parent pid changes when its parent dies, on every
    POSIX system, so the poll needs nothing of the kernel or sandbox beyond that; it costs a
    wake-up every half second."""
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
    enable_compilation_cache()
    try:
        return _call(fn, args)
    finally:
        if _orphaned():
            os._exit(0)
