"""Our PPO against Brax's PPO, same env and budget, in one process → `benchmarks/ppo_vs_brax/result.json`.

`python -m experiments.ppo_vs_brax [--env point_maze] [--steps 1000000]`

Both use 256 envs, 32-step rollouts, 8 minibatches, 4 epochs, (64, 64) MLPs as each
library builds them, lr 3e-4, γ 0.99, λ 0.95, clip 0.2, observation normalisation. Brax trains
the hrljax env through `hrljax.envs.brax_adapter.BraxAdapter` with its own wrappers. Ours
also takes Brax's defaults of no value clipping and no gradient clipping (CleanRL's clips, our
defaults, keep PPO from solving PointMaze; see `PPOConfig.max_grad_norm`). Run it with a fresh
`HRLJAX_CACHE_DIR` so both compile cold.
Reported: wall-clock (compile included) and env steps/s of each overall and in steady state
(ours: median chunk after the first; Brax: its `training/sps` past the first epochs), the ratios,
and the deterministic policy's mean return over 100 evaluation episodes (the same evaluator
for both).
"""

from __future__ import annotations

import argparse
import functools
import json
import pathlib
import time

import jax
import numpy as np
from brax.training.agents.ppo import networks as brax_ppo_networks
from brax.training.agents.ppo import train as brax_ppo

import hrljax
from experiments.report import with_provenance
from hrljax.agents.common.acting import evaluate, to_env_action
from hrljax.agents.ppo import PPOConfig, make_train
from hrljax.envs.brax_adapter import BraxAdapter
from hrljax.io.cache import enable_compilation_cache

ROOT = pathlib.Path(__file__).resolve().parents[1]
NUM_ENVS, UNROLL, MINIBATCHES, EPOCHS = 256, 32, 8, 4


def ours(env, steps: int, seed: int):
    """Host loop over compiled chunks; returns (wall, steady steps/s, steps, eval return)."""
    config = PPOConfig(num_envs=NUM_ENVS, num_steps=UNROLL, total_steps=steps, chunk_steps=NUM_ENVS * UNROLL * 10,
                       num_minibatches=MINIBATCHES, update_epochs=EPOCHS, lr=3e-4, anneal_lr=False,
                       clip_value=False, max_grad_norm=None)  # as Brax's PPO: no value clip, no grad clip
    trainer = make_train(config, env)
    chunk = jax.jit(trainer.chunk)
    t0 = time.perf_counter()
    state = trainer.init(jax.random.PRNGKey(seed))
    times = []
    for _ in range(trainer.num_chunks):
        tc = time.perf_counter()
        state, _ = chunk(state)
        jax.block_until_ready(state)
        times.append(time.perf_counter() - tc)
    wall = time.perf_counter() - t0
    ret = evaluate(env, trainer.act, state, jax.random.PRNGKey(123), 100).returns
    steady = config.chunk_steps / float(np.median(times[1:]))
    return wall, steady, int(trainer.num_chunks * config.chunk_steps), float(np.mean(ret))


def brax(env, steps: int, seed: int):
    adapter = BraxAdapter(env)
    factory = functools.partial(brax_ppo_networks.make_ppo_networks, policy_hidden_layer_sizes=(64, 64),
                                value_hidden_layer_sizes=(64, 64))
    sps = []
    t0 = time.perf_counter()
    make_policy, params, _ = brax_ppo.train(
        adapter, num_timesteps=steps, episode_length=env.episode_length, num_envs=NUM_ENVS,
        batch_size=NUM_ENVS // MINIBATCHES, num_minibatches=MINIBATCHES,  # 256 unrolls per iteration, as ours
        unroll_length=UNROLL, num_updates_per_batch=EPOCHS, learning_rate=3e-4, entropy_cost=0.0,
        discounting=0.99, gae_lambda=0.95, clipping_epsilon=0.2, normalize_observations=True,
        num_evals=6, seed=seed, network_factory=factory,
        progress_fn=lambda step, metrics: sps.append(metrics.get("training/sps", np.nan)))
    wall = time.perf_counter() - t0
    policy = make_policy(params, deterministic=True)

    def act(_, obs):
        return to_env_action(env, policy(obs, jax.random.PRNGKey(0))[0])

    ret = evaluate(env, act, None, jax.random.PRNGKey(123), 100).returns
    steady = float(np.nanmedian(sps[2:])) if len(sps) > 2 else float("nan")  # past the compiling epoch
    return wall, steady, steps, float(np.mean(ret))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="point_maze")
    p.add_argument("--steps", type=int, default=1_000_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "ppo_vs_brax" / "result.json"))
    args = p.parse_args(argv)
    enable_compilation_cache()
    env = hrljax.make(args.env)
    rows = {}
    for name, fn in (("hrljax", ours), ("brax", brax)):
        wall, steady, steps, ret = fn(env, args.steps, args.seed)
        rows[name] = {"wall_s": wall, "env_steps": steps, "env_steps_per_s": steps / wall,
                      "steady_env_steps_per_s": steady, "eval_return": ret}
        print(f"{name:<7} {steps:,} steps in {wall:.1f} s ({steps / wall:,.0f} steps/s overall, "
              f"{steady:,.0f} steady); eval return {ret:.2f}")
    ratio = rows["hrljax"]["env_steps_per_s"] / rows["brax"]["env_steps_per_s"]
    steady_ratio = rows["hrljax"]["steady_env_steps_per_s"] / rows["brax"]["steady_env_steps_per_s"]
    print(f"steps/s ratio hrljax / brax: {ratio:.2f} overall, {steady_ratio:.2f} steady")
    out = {"env": args.env, "budget": args.steps, "runs": rows, "steps_per_s_ratio": ratio,
           "steady_steps_per_s_ratio": steady_ratio}
    pathlib.Path(args.out).write_text(json.dumps(with_provenance("experiments.ppo_vs_brax", out), indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
