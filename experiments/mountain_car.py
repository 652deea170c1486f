"""The navigation study reproduced: how fast each agent solves MountainCar on 2 CPU cores → `benchmarks/mountain_car/result.json`.

`python -m experiments.mountain_car [--algos td3 ddpg ...] [--seeds N]`

Each entry is one `hrljax.runner.train` run that, after every chunk, evaluates the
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
import tempfile
import time

from experiments.report import with_provenance
from hrljax.agents.registry import agent, algorithms
from hrljax.runner import RunConfig, train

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


class _Threshold:
    """The run's `Monitor` (`hrljax.runner.Monitor`): ends it at the first chunk whose
    evaluation (`eval_return`, the runner's greedy episodes after every chunk) reaches
    `threshold`, noting that chunk's steps, wall-clock since `t_start` and episodes so far."""

    def __init__(self, threshold: float, t_start: float):
        self.threshold, self.t_start, self.solved_at = threshold, t_start, None

    def __call__(self, state, row: dict) -> bool:
        if row["eval_return"] < self.threshold:
            return False
        self.solved_at = {"steps": int(row["steps"]), "wall_s": time.perf_counter() - self.t_start,
                          "episodes": int(row["episodes_total"]) if "episodes_total" in row else None}
        return True


def run_entry(algo: str, seed: int, eval_episodes: int) -> dict:
    """One `hrljax.runner.train` run of `algo` on its entry's env (in a scratch run directory),
    evaluated on `eval_episodes` greedy episodes after every chunk, until the threshold or the
    budget; the row is read from the run's `metrics.jsonl`."""
    env_name, threshold, budget, overrides = ENTRIES[algo]
    config_cls = agent(algo)[0]
    fields = {f.name for f in dataclasses.fields(config_cls)}
    config = config_cls(**{k: v for k, v in overrides.items() if k in fields}, total_steps=budget)
    monitor = _Threshold(threshold, time.perf_counter())
    with tempfile.TemporaryDirectory() as scratch:
        run = RunConfig(env=env_name, algo=algo, seed=seed, runs_dir=scratch, eval_every=1,
                        eval_episodes=eval_episodes, checkpoint_every=-(-budget // config.chunk_steps), progress=False)
        run_dir = train(run, config, monitor=monitor)
        rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    curve = [(int(r["steps"]), r["eval_return"]) for r in rows]
    return {"algo": algo, "env": env_name, "seed": seed, "threshold": threshold, "budget_steps": budget,
            "solved": monitor.solved_at is not None, "solved_at": monitor.solved_at,
            "best_eval": max(ret for _, ret in curve),
            "first_chunk_s": config.chunk_steps / rows[0]["env_steps_per_s"],  # the first call compiles (upper bound)
            "wall_s": time.perf_counter() - monitor.t_start, "curve": curve, "config": dataclasses.asdict(config)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--algos", nargs="*", default=[a for a in ENTRIES if a in algorithms()])
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--eval-episodes", type=int, default=100)
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "mountain_car" / "result.json"))
    args = p.parse_args(argv)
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
