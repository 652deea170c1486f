"""TD3 on PointMaze (s = 4), 5 seeds in one vmapped run, against 1 seed → `benchmarks/point_maze_td3/result.json`.

`python -m experiments.point_maze_td3 [--seeds 5] [--total-steps N]`

Reports, per seed, the 100-episode training average (the dissertation's "solved" ≥ 90,
`docs/studies/hrl.md`) after every chunk, the env steps and wall-clock at which every seed was solved, and the
cost of 5 vmapped seeds relative to 1 (the same config run alone).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import tempfile
import time

import numpy as np

from experiments.hrl_point import TD3_POINT, Window, as_floats, metrics_rows
from experiments.hrl_point_report import crossing
from experiments.report import with_provenance
from hrljax.agents.td3 import TD3Config
from hrljax.runner import RunConfig, train

ROOT = pathlib.Path(__file__).resolve().parents[1]


def run(seeds: int, config: TD3Config, window: int = 100, max_chunks: int | None = None) -> dict:
    """`seeds` seeds of `config` on PointMaze as one `hrljax.runner.train` run (in a scratch run
    directory) until every seed's 100-episode average is ≥ 90 (`hrl_point.Window`, chunk means),
    the budget, or `max_chunks` chunks; the curve and each chunk's seconds are read from the
    run's `metrics.jsonl`."""
    window_monitor = Window(f"td3 point_maze {seeds} seeds", window, [[] for _ in range(seeds)], stop_when_solved=True)
    chunks = []

    def monitor(state, row):
        chunks.append(row["steps"])
        solved = window_monitor(state, row)
        return solved or (max_chunks is not None and len(chunks) >= max_chunks)

    with tempfile.TemporaryDirectory() as scratch:
        run_config = RunConfig(env="point_maze", algo="td3", num_seeds=seeds, runs_dir=scratch, eval_every=0,
                               checkpoint_every=-(-config.total_steps // config.chunk_steps), progress=False)
        rows = metrics_rows(train(run_config, config, monitor=monitor))
    curve = [{"steps": int(r["steps"]), "wall_s": r["wall_s"], "avg100": as_floats(r["per_seed"]["avg100"])}
             for r in rows]
    crossed = crossing(curve)
    solved_at = next(({"steps": c["steps"], "wall_s": c["wall_s"]} for c in curve if c["steps"] == crossed), None)
    durations = [config.chunk_steps * seeds / r["env_steps_per_s"] for r in rows]
    steady = durations[1:] or durations
    return {"seeds": seeds, "solved_at": solved_at, "curve": curve, "wall_s": time.perf_counter() - window_monitor.t0,
            "chunk_s": float(np.mean(steady)), "first_chunk_s": durations[0]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--total-steps", type=int, default=400_000)
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "point_maze_td3" / "result.json"))
    args = p.parse_args(argv)
    # Dissertation Point settings where they fit (`docs/studies/hrl.md`): 2x128 hidden, batch 64, γ 0.99,
    # τ 0.005, target noise 0.2 clip 0.5, delay 2; exploration noise 0.2 instead of its ε-decay.
    config = TD3Config(total_steps=args.total_steps, **TD3_POINT)
    many = run(args.seeds, config)
    one = run(1, config, max_chunks=6)  # timing only: steady-state seconds per chunk
    result = {"config": dataclasses.asdict(config), "vmapped": many, "single": one,
              "cost_ratio_per_chunk": many["chunk_s"] / one["chunk_s"]}
    pathlib.Path(args.out).write_text(json.dumps(with_provenance("experiments.point_maze_td3", result), indent=1) + "\n")
    for label, r in (("vmapped", many), ("single", one)):
        s = r["solved_at"]
        print(f"{label}: {r['seeds']} seeds, {r['chunk_s']:.2f} s/chunk, " + (f"all solved at {s['steps']:,} steps/seed in {s['wall_s']:.0f} s"
              if s else f"not all solved in {r['curve'][-1]['steps']:,} steps; last avg100 {r['curve'][-1]['avg100']}"))
    print(f"{args.seeds} seeds cost {result['cost_ratio_per_chunk']:.2f}x one seed per chunk")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
