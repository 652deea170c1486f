"""A run directory's records: the resolved config and the code that trained it, `metrics.jsonl`,
TensorBoard events, and a console progress bar (steps/s, ETA, last eval return).

A resumed run reads as one run: `RunLogger` started at `initial_steps` > 0 first drops
the `metrics.jsonl` rows past that step (those the killed process logged after its last
checkpoint) and opens TensorBoard with `purge_step` so its viewer discards them too."""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import os
import pathlib
from importlib.metadata import version
from typing import Any

from tensorboardX import SummaryWriter
from tqdm import tqdm

from hrljax.io.errors import disk_full, is_disk_full
from hrljax.runtime import host_cpu


def jsonable(value: Any) -> Any:
    """`value` as JSON holds it: dataclasses and dicts as dicts, tuples as lists, non-finite
    floats as None (what `config.json` stores, so configs compare in this form)."""
    if dataclasses.is_dataclass(value):
        return {f.name: jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


REPO = pathlib.Path(__file__).resolve().parents[2]
"""The repository (`pyproject.toml`'s folder; hrljax is installed editable)."""

SOURCE_DIRS = ("hrljax", "envs_xml")
"""Folders of the repository (beside `pyproject.toml`) whose files decide what a result is: the
package's Python source and the committed MJCF models."""


def source_digest(root: str | pathlib.Path, folders: tuple[str, ...] = SOURCE_DIRS) -> str:
    """SHA-256 (16 hex digits) over the relative path and bytes of every `*.py` and `*.xml`
    file under `root/<folder>` for each of `folders`: any edit to one changes it (a
    docstring's too); other files (`__pycache__`, logs) do not count."""
    root = pathlib.Path(root)
    digest = hashlib.sha256()
    for folder in folders:
        for path in sorted(p for p in (root / folder).rglob("*") if p.suffix in (".py", ".xml") and p.is_file()):
            digest.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


@functools.cache
def code_fingerprint() -> dict:
    """What a run trained or a result computed in this process depends on besides its settings (JSON):
    `source`, `source_digest` of this repository's `SOURCE_DIRS`; the versions of
    jax, jaxlib, mujoco and mujoco-mjx; `XLA_FLAGS` as `hrljax.runtime` set it (the
    fast-compile setting of `make test` gives other floats); and `cpu`,
    `hrljax.runtime.host_cpu` (XLA compiles for the machine, and two machines give other
    floats: the module docstring of `hrljax.runtime`). Computed once per process."""
    return {"source": source_digest(REPO),
            **{name: version(name) for name in ("jax", "jaxlib", "mujoco", "mujoco-mjx")},
            "xla_flags": os.environ.get("XLA_FLAGS", ""), "cpu": host_cpu()}


def code_history(run_dir: pathlib.Path, from_chunk: int) -> list[dict]:
    """The `code` entry of a run's `config.json`: the one already saved there (a list), and
    `code_fingerprint` with `from_chunk` (the chunk this process starts or resumes at)
    appended when it differs from the newest entry. So a run resumed under edited code says
    from which chunk on that code trained it."""
    path = pathlib.Path(run_dir) / "config.json"
    try:
        saved = json.loads(path.read_text()).get("code")
    except (FileNotFoundError, json.JSONDecodeError, AttributeError):  # none yet, or not a record
        saved = None
    history = list(saved) if isinstance(saved, list) else []
    now = code_fingerprint()
    if not history or {k: v for k, v in history[-1].items() if k != "from_chunk"} != now:
        history.append({"from_chunk": int(from_chunk), **now})
    return history


def write_whole(path: str | pathlib.Path, text: str) -> None:
    """Writes `text` to `path` (its folder created) through a temporary file renamed over it,
    so a crash while writing leaves the previous file, or none, never a part."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def write_config(run_dir: pathlib.Path, **configs: Any) -> pathlib.Path:
    """Saves the resolved configs (dataclasses, dicts, scalars) as `<run_dir>/config.json`,
    the file `hrljax.agents.runs.load_run` rebuilds a run from; returns its path."""
    path = pathlib.Path(run_dir) / "config.json"
    write_whole(path, json.dumps(jsonable(configs), indent=2) + "\n")
    return path


def truncate_metrics(path: str | pathlib.Path, steps: float) -> int:
    """Drops the rows of the `metrics.jsonl` at `path` whose `steps` exceed `steps`, and
    any line that is not a JSON row (a line cut by a kill); rewrites it whole (through a
    temporary file) only when something goes. Returns the number of lines dropped (0 when the
    file does not exist)."""
    path = pathlib.Path(path)
    if not path.is_file():
        return 0
    lines = path.read_text().splitlines()
    kept = []
    for line in lines:
        try:
            row = json.loads(line)
            if float(row["steps"]) <= steps:
                kept.append(line)
        except (ValueError, KeyError, TypeError):
            continue
    if len(kept) != len(lines):
        write_whole(path, "".join(line + "\n" for line in kept))
    return len(lines) - len(kept)


class RunLogger:
    """Writes one run's records under `run_dir`.

    Args:
      run_dir: the run directory (created).
      total_steps: env steps of the whole run, for the progress bar.
      initial_steps: steps already done (when resuming): rows logged past it are dropped
        (`truncate_metrics`) and TensorBoard purges its events past it.
      log: where the note on dropped rows goes (default: nowhere).
    """

    def __init__(self, run_dir: pathlib.Path, total_steps: int, initial_steps: int = 0,
                 progress: bool = True, log=None):
        self.run_dir = pathlib.Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self._path = self.run_dir / "metrics.jsonl"
        if initial_steps > 0:
            dropped = truncate_metrics(self._path, initial_steps)
            if dropped and log is not None:
                log(f"{self._path}: dropped {dropped} rows past step {initial_steps} (logged after the "
                    "checkpoint this run resumes from)")
        self._metrics = open(self._path, "a")
        self._tb = SummaryWriter(str(self.run_dir / "tb"), purge_step=initial_steps + 1 if initial_steps > 0 else None)
        self._bar = tqdm(total=total_steps, initial=initial_steps, unit="step", dynamic_ncols=True,
                         disable=not progress)
        self._last_eval = float("nan")

    def write_config(self, **configs: Any) -> None:
        """Saves the resolved configs as `config.json` (`write_config`)."""
        write_config(self.run_dir, **configs)

    def log(self, steps: int, scalars: dict[str, float], per_seed: dict[str, list[float]] | None = None) -> None:
        """Appends one `metrics.jsonl` row and TensorBoard scalars at x = `steps`; moves the bar.
        `per_seed` (metric → one float per seed) goes into the row as `per_seed`, not to
        TensorBoard (non-finite values are written as null)."""
        row = {"steps": int(steps), **{k: jsonable(float(v)) for k, v in scalars.items()}}
        if per_seed is not None:
            row["per_seed"] = {k: [jsonable(float(x)) for x in v] for k, v in per_seed.items()}
        try:
            self._metrics.write(json.dumps(row) + "\n")
            self._metrics.flush()
        except OSError as err:
            if is_disk_full(err):
                raise disk_full(f"the metrics row of step {int(steps)}", self._path) from err
            raise
        for key, value in scalars.items():
            if math.isfinite(float(value)):
                self._tb.add_scalar(key, float(value), int(steps))
        self._tb.flush()
        if "eval_return" in scalars and math.isfinite(float(scalars["eval_return"])):
            self._last_eval = float(scalars["eval_return"])
        self._bar.set_postfix(steps_per_s=f"{scalars.get('env_steps_per_s', float('nan')):,.0f}",
                              eval=f"{self._last_eval:.2f}")
        self._bar.update(int(steps) - self._bar.n)

    def close(self) -> None:
        """Flushes and closes every record."""
        self._bar.close()
        self._tb.close()
        self._metrics.close()
