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
import time

import jax
import numpy as np

import hrljax
from experiments.report import with_provenance
from hrljax.agents.td3 import TD3Config, make_train
from hrljax.batching import SEED_AXIS
from hrljax.io.cache import enable_compilation_cache

ROOT = pathlib.Path(__file__).resolve().parents[1]


def run(seeds: int, config: TD3Config, window: int = 100, max_chunks: int | None = None) -> dict:
    env = hrljax.make("point_maze")
    trainer = make_train(config, env)
    chunk = jax.jit(jax.vmap(trainer.chunk, axis_name=SEED_AXIS))  # hrljax.batching
    t0 = time.perf_counter()
    state = jax.jit(jax.vmap(trainer.init))(jax.random.split(jax.random.PRNGKey(0), seeds))
    returns = [[] for _ in range(seeds)]  # per-seed episode returns, in chunk order (chunk means)
    curve, solved_at, durations = [], None, []
    for _ in range(min(trainer.num_chunks, max_chunks or trainer.num_chunks)):
        tc = time.perf_counter()
        state, m = chunk(state)
        jax.block_until_ready(state)
        durations.append(time.perf_counter() - tc)
        ended, ret = np.asarray(m["episodes"]), np.asarray(m["episode_return"])
        for s in range(seeds):  # each chunk's mean return stands for its `ended` episodes
            returns[s].extend([float(ret[s])] * int(ended[s]))
        avg = [float(np.mean(r[-window:])) if r else float("nan") for r in returns]
        steps = int(np.asarray(m["steps"])[0])
        curve.append({"steps": steps, "wall_s": time.perf_counter() - t0, "avg100": avg})
        if solved_at is None and all(a >= 90 for a in avg if np.isfinite(a)) and all(np.isfinite(avg)):
            solved_at = {"steps": steps, "wall_s": time.perf_counter() - t0}
            break
    steady = durations[1:] or durations
    return {"seeds": seeds, "solved_at": solved_at, "curve": curve, "wall_s": time.perf_counter() - t0,
            "chunk_s": float(np.mean(steady)), "first_chunk_s": durations[0]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--total-steps", type=int, default=400_000)
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "point_maze_td3" / "result.json"))
    args = p.parse_args(argv)
    enable_compilation_cache()
    # Dissertation Point settings where they fit (`docs/studies/hrl.md`): 2x128 hidden, batch 64, γ 0.99,
    # τ 0.005, target noise 0.2 clip 0.5, delay 2; exploration noise 0.2 instead of its ε-decay.
    config = TD3Config(num_envs=16, total_steps=args.total_steps, chunk_steps=8_000, learning_starts=10_000,
                       batch_size=64, buffer_size=100_000, actor_lr=3e-4, critic_lr=1e-3,
                       actor_hidden=(128, 128), critic_hidden=(128, 128), exploration_noise=0.2,
                       updates_per_step=4)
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
