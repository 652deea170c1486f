"""The navigation study reproduced: how fast each agent solves MountainCar on 2 CPU cores → `benchmarks/mountain_car/result.json`.

`python -m experiments.mountain_car [--algos td3 ddpg ...] [--seeds N]`

Each entry trains with the host loop's chunk function and, after every chunk, evaluates the
deterministic policy on 100 episodes (`docs/studies/mountain_car.md`: solved = mean ≥ 90 on the continuous env, ≥ −110
on the discrete one). It records the env steps and the wall-clock (compile included and
excluded) at which the threshold was first met, or the best evaluation if the budget ran out.
The navigation study's figures to beat: Q-learning 283,600 episodes (22 min), DQN 1,356 episodes (1.75 h),
TD3 1,156 episodes (10 h), PPO 21 iterations (4 min, 16 processes).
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
from hrljax.agents.common.acting import evaluate
from hrljax.agents.registry import agent, algorithms
from hrljax.io.cache import enable_compilation_cache

ROOT = pathlib.Path(__file__).resolve().parents[1]

# (env, threshold, budget [env steps], config overrides); sources in the comments.
ENTRIES = {
    # SB3 zoo TD3/DDPG MountainCarContinuous: OU noise σ 0.5, ≈93.5 after 300k steps (`docs/studies/mountain_car.md`).
    "td3": ("mountain_car_continuous", 90.0, 300_000,
            dict(num_envs=4, chunk_steps=10_000, learning_starts=10_000, noise="ou", exploration_noise=0.5,
                 actor_lr=1e-3, critic_lr=1e-3, batch_size=256)),
    "ddpg": ("mountain_car_continuous", 90.0, 300_000,
             dict(num_envs=4, chunk_steps=10_000, learning_starts=10_000, noise="ou", exploration_noise=0.5,
                  batch_size=256)),
    # CleanRL PPO defaults (16 envs x 128 steps), 64 envs for more exploration; no tuning beyond that.
    "ppo": ("mountain_car_continuous", 90.0, 1_000_000,
            dict(num_envs=64, num_steps=32, chunk_steps=65_536, num_minibatches=8)),
    # SB3 zoo DQN MountainCar-v0: lr 4e-3, batch 128, buffer 10k, γ 0.98, train_freq 16 with 8
    # gradient steps (here 16 envs and 8 updates per vectorised step), target every 600 env steps
    # (≈ 300 updates), ε → 0.07 over 20 %, [256, 256].
    "dqn": ("mountain_car", -110.0, 300_000,
            dict(num_envs=16, chunk_steps=8_000, learning_starts=1_000, lr=4e-3, batch_size=128,
                 buffer_size=10_000, gamma=0.98, updates_per_step=8, target_update_every=300,
                 exploration_fraction=0.2, epsilon_end=0.07, hidden=(256, 256))),
    # The navigation study: 12 x 12 buckets; α 0.1, γ 0.99; 16 envs.
    "qlearning": ("mountain_car", -110.0, 20_000_000,
                  dict(num_envs=16, chunk_steps=500_000, exploration_fraction=0.5)),
}


def run_entry(algo: str, seed: int, eval_episodes: int) -> dict:
    env_name, threshold, budget, overrides = ENTRIES[algo]
    env = hrljax.make(env_name)
    config_cls, make_train = agent(algo)
    fields = {f.name for f in dataclasses.fields(config_cls)}
    config = config_cls(**{k: v for k, v in overrides.items() if k in fields}, total_steps=budget)
    trainer = make_train(config, env)
    chunk = jax.jit(trainer.chunk)
    score = jax.jit(lambda s, k: evaluate(env, trainer.act, s, k, eval_episodes).returns.mean())
    t_start = time.perf_counter()
    state = jax.jit(trainer.init)(jax.random.PRNGKey(seed))
    jax.block_until_ready(state)
    compile_s, best, solved_at, curve = 0.0, -np.inf, None, []
    for i in range(trainer.num_chunks):
        t0 = time.perf_counter()
        state, metrics = chunk(state)
        jax.block_until_ready(state)
        if i == 0:
            compile_s = time.perf_counter() - t0  # the first call compiles (upper bound)
        ret = float(score(state, jax.random.PRNGKey(10_000 + i)))
        steps = int(np.asarray(metrics["steps"]))
        curve.append((steps, ret))
        best = max(best, ret)
        if ret >= threshold:
            solved_at = {"steps": steps, "wall_s": time.perf_counter() - t_start,
                         "episodes": None if "episodes_total" not in metrics else int(metrics["episodes_total"])}
            break
    return {"algo": algo, "env": env_name, "seed": seed, "threshold": threshold, "budget_steps": budget,
            "solved": solved_at is not None, "solved_at": solved_at, "best_eval": best,
            "first_chunk_s": compile_s, "wall_s": time.perf_counter() - t_start, "curve": curve,
            "config": dataclasses.asdict(config)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--algos", nargs="*", default=[a for a in ENTRIES if a in algorithms()])
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--eval-episodes", type=int, default=100)
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "mountain_car" / "result.json"))
    args = p.parse_args(argv)
    enable_compilation_cache()
    out = pathlib.Path(args.out)
    rows = json.loads(out.read_text())["runs"] if out.exists() else []
    for algo in args.algos:
        rows = [r for r in rows if r["algo"] != algo]
        for seed in range(args.seeds):
            row = run_entry(algo, seed, args.eval_episodes)
            rows.append(row)
            where = (f"solved at {row['solved_at']['steps']:,} steps, {row['solved_at']['wall_s']:.1f} s"
                     if row["solved"] else f"not solved in {row['budget_steps']:,} steps (best {row['best_eval']:.1f})")
            print(f"{algo:<10} {row['env']:<24} seed {seed}: {where}; first chunk {row['first_chunk_s']:.1f} s")
    out.write_text(json.dumps(with_provenance("experiments.mountain_car", {"runs": rows}), indent=1) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
