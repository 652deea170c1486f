"""Run records on disk: finding run directories and reading how far each got, without loading
any trained state (no JAX program is built).

A run directory is `<runs_dir>/<env>/<algo>/<name>/` with `config.json` (`{"run": RunConfig,
"agent": the agent's config}`) and `checkpoints/<chunk>/` (`docs/runs.md`). Rebuilding a run's
trainer and state is `hrljax.agents.runs.load_run`.
"""

from __future__ import annotations

import json
import pathlib
from collections.abc import Sequence

from hrljax.io.checkpoint import Checkpointer


def run_progress(run_dir: str | pathlib.Path) -> tuple[int, int]:
    """`(chunk of the newest checkpoint, chunks in the run)` of a run directory; the run's
    chunks are `ceil(total_steps / chunk_steps)` of the agent config in its `config.json`
    (0 newest when it has no checkpoint)."""
    run_dir = pathlib.Path(run_dir)
    agent_values = json.loads((run_dir / "config.json").read_text())["agent"]
    ckpt = Checkpointer(run_dir / "checkpoints")  # its steps: complete checkpoints only, not orbax's temporaries
    try:
        newest = max(ckpt.steps(), default=0)
    finally:
        ckpt.close()
    return newest, -(-agent_values["total_steps"] // agent_values["chunk_steps"])


def newest_checkpoint(run_dir: str | pathlib.Path) -> tuple[str, int]:
    """Name (its chunk) and modification time [ns] of a run's newest checkpoint: what tells a
    resumed or retrained run from the one a cached result was made from (ValueError if none)."""
    run_dir = pathlib.Path(run_dir)
    found = [p for p in (run_dir / "checkpoints").glob("[0-9]*") if p.name.isdigit()]
    if not found:
        raise ValueError(f"{run_dir}: no checkpoint under checkpoints/")
    newest = max(found, key=lambda p: int(p.name))
    return newest.name, newest.stat().st_mtime_ns


def find_runs(runs_dir: str | pathlib.Path, env_name: str, algos: Sequence[str] | None = None,
              finished: bool = False) -> list[pathlib.Path]:
    """Run directories with a checkpoint under `<runs_dir>/<env_name>/*/`, newest per algo only
    (sorted by algo); `algos` restricts them (ValueError names one that has none). With
    `finished`, only runs whose newest checkpoint is their last chunk (`run_progress`)
    count: a run stopped half way does not stand in for a trained one."""
    base = pathlib.Path(runs_dir) / env_name
    found: dict[str, pathlib.Path] = {}
    for cfg in sorted(base.glob("*/*/config.json")):
        run_dir = cfg.parent
        if any((run_dir / "checkpoints").glob("[0-9]*")):
            if finished:
                done, total = run_progress(run_dir)
                if done < total:
                    continue
            found[run_dir.parent.name] = run_dir  # sorted: the newest name wins
    if algos is not None:
        missing = [a for a in algos if a not in found]
        if missing:
            what = "finished run" if finished else "trained run"
            raise ValueError(f"no {what} of {', '.join(missing)} for env {env_name!r} under {base}")
        found = {a: found[a] for a in algos}
    return [found[a] for a in sorted(found)]
