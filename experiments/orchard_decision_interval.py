"""Does HDDPG collide less when its manager decides less often? HDDPG over the pipeline's workers
with one decision every c env steps → ``benchmarks/orchard_decision_interval.{json,md}``.

Seed 000's HDDPG, and the pipeline's, picks a worker every step (``segment_steps`` c = 1). Half
of its collisions with walking humans begin while the base-avoiding worker W4 is driving
(``experiments/orchard_collisions.py``); one reading is that the manager switches away before W4
has got clear. With c > 1 a chosen worker acts for at least c steps. Each c keeps the rest of the
pipeline's HDDPG stage (``hrljax.pipelines.orchard.stages``) and what a decision-per-step manager
gets per unit of time: discount ``0.99^c`` per decision (rounded to 3 digits) and ``2c`` gradient
updates per decision (the stage's 2 per step). The run is trained (or, finished, found) under
``--runs-dir`` with :func:`hrljax.pipelines.stages.run_stage`, then evaluated as the pipeline
evaluates its rows (:func:`~hrljax.pipelines.orchard.evaluate_run`: its key, 5 seeds × 20 greedy
episodes; a manager with c > 1 acts through :func:`hrljax.agents.hrl.rollout.greedy_policy`). The
c = 1 row is the committed table's (``benchmarks/orchard.json``, the same workers bit for bit when
``--workers-dir`` holds the pipeline's).

    python -m experiments.orchard_decision_interval --workers-dir RUNS --runs-dir SCRATCH [--intervals 5]

``RUNS`` holds the trained workers (``make train ENV=orchard ARGS="--runs-dir RUNS"``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "orchard_decision_interval.json"
COLUMNS = ("return", "apples", "collisions", "human_collisions", "base_travel_m", "steps_per_apple")


def interval_config(workers_dir: str, c: int, manager_steps: int):
    """The pipeline's HDDPG stage config with one decision every ``c`` steps (module docstring)."""
    from hrljax.pipelines import orchard

    base = next(cfg for env, algo, _, cfg in orchard.stages(orchard.PipelineConfig(
        runs_dir=workers_dir, manager_steps=manager_steps)) if algo == "hddpg")
    return dataclasses.replace(base, segment_steps=c, gamma=round(base.gamma ** c, 3),
                               updates_per_segment=base.updates_per_segment * c)


def markdown(results: dict, meta: dict) -> str:
    """The rows as a table (mean ± std over seeds)."""
    lines = ["# HDDPG with one manager decision every c steps", "",
             f"{meta['seeds']} seeds × {meta['episodes']} greedy episodes, the pipeline's key; workers from "
             f"`{meta['workers_dir']}`. c = 1 is `benchmarks/orchard.json`'s HDDPG row.", "",
             "| c | " + " | ".join(COLUMNS) + " | train s |", "|---" * (len(COLUMNS) + 2) + "|"]
    for name, row in results.items():
        cells = [f"{row[k]['mean']:.2f} ± {row[k]['std']:.2f}" for k in COLUMNS]
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {row.get('train_s', float('nan')):.0f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--workers-dir", default="runs", help="where the pipeline's trained workers are")
    p.add_argument("--runs-dir", required=True, help="where the managers are trained (a scratch folder)")
    p.add_argument("--intervals", nargs="+", type=int, default=[5], help="decision intervals c [env steps]")
    p.add_argument("--manager-steps", type=int, default=300_000, help="env steps per seed (the pipeline's)")
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--out", default=str(OUT))
    args = p.parse_args(argv)
    if any(c < 1 for c in args.intervals):
        p.error(f"--intervals must be >= 1 step, got {args.intervals}")

    import jax

    from hrljax.io.cache import enable_compilation_cache
    from hrljax.pipelines.orchard import EVAL_KEY, evaluate_run
    from hrljax.pipelines.stages import run_seconds, run_stage

    enable_compilation_cache()
    committed = json.loads((ROOT / "benchmarks" / "orchard.json").read_text())["results"]["hddpg"]
    results = {"1 (the table)": committed}
    t0 = time.perf_counter()
    for c in args.intervals:
        config = interval_config(args.workers_dir, c, args.manager_steps)  # the stages save it absolute
        run_dir = run_stage(args.runs_dir, "orchard", "hddpg", args.seeds, config, tag="interval")
        row = evaluate_run(run_dir, args.episodes, jax.random.PRNGKey(EVAL_KEY))
        results[str(c)] = {**row, "train_s": run_seconds(run_dir), "run": str(run_dir)}
        print(f"c = {c}: " + ", ".join(f"{k} {row[k]['mean']:.2f}" for k in COLUMNS), flush=True)
    meta = {"workers_dir": args.workers_dir, "seeds": args.seeds, "episodes": args.episodes,
            "intervals": args.intervals, "manager_steps": args.manager_steps, "wall_s": time.perf_counter() - t0,
            "command": "python -m experiments.orchard_decision_interval " + " ".join(sys.argv[1:] if argv is None else argv)}
    out = pathlib.Path(args.out)
    out.write_text(json.dumps({"meta": meta, "results": results}, indent=1) + "\n")
    out.with_suffix(".md").write_text(markdown(results, meta))
    print(markdown(results, meta))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
