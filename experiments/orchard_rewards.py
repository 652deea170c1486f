"""Does the orchard's task reward pay for harvesting? → ``benchmarks/orchard_rewards.json``.

A manager that maximises the full task's return only harvests if harvesting scores better than
doing nothing. This evaluates three fixed policies over the newest trained workers under
``runs/`` (``make train ENV=orchard`` trains them) under each reward setting given:

* ``still`` — every command 0 (no human walks where the platform starts: it collides 0 times);
* ``random`` — a uniform random action every step (the pipeline's ``random`` row);
* ``reach only`` — :func:`~hrljax.envs.orchard.harvest_rule` with both clearances 0: base reach
  until arrival, then arm reach, never an avoid worker;
* ``rule`` — :func:`~hrljax.envs.orchard.harvest_rule` with its default clearances.

Each row: mean return, apples, touching steps, collisions and the collisions in which a walking
human is touched, over ``--episodes`` episodes (the same keys for every setting, so the policies'
motions are the same and only the reward differs).

    python -m experiments.orchard_rewards [--episodes 20] [--settings 0.1,1 0.02,10]
"""

from __future__ import annotations

import argparse
import json
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--settings", nargs="+", default=["0.1,1", "0.02,10"],
                   help="avoid_weight,apple_bonus pairs (the first is the reward before session 7)")
    p.add_argument("--runs-dir", default="runs")
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "orchard_rewards.json"))
    args = p.parse_args(argv)

    import functools

    import jax
    import jax.numpy as jnp

    import hrljax
    from hrljax.envs.orchard import harvest_rule
    from hrljax.eval.episodes import episode_metrics
    from hrljax.io.cache import enable_compilation_cache
    from hrljax.pipelines.orchard import random_policy, rule_policy

    enable_compilation_cache()
    rows = []
    for setting in args.settings:
        avoid_weight, apple_bonus = (float(x) for x in setting.split(","))
        env = hrljax.make("orchard", avoid_weight=avoid_weight, apple_bonus=apple_bonus)
        reach_only = functools.partial(harvest_rule, base_clearance=0.0, arm_clearance=0.0)
        policies = {"still": lambda obs, key: jnp.zeros(env.action_size), "random": random_policy(env),
                    "reach only": rule_policy(env, args.runs_dir, reach_only),
                    "rule": rule_policy(env, args.runs_dir)}
        for name, policy in policies.items():
            out = jax.jit(lambda k, policy=policy: episode_metrics(env, policy, k, args.episodes))(
                jax.random.PRNGKey(1))
            row = {"avoid_weight": avoid_weight, "apple_bonus": apple_bonus, "policy": name,
                   **{k: float(out[m].mean()) for k, m in (("return", "return"), ("apples", "picked"),
                                                           ("touching_steps", "touching"),
                                                           ("collisions", "collision"),
                                                           ("human_collisions", "human_collision"),
                                                           ("length", "length"))}}
            rows.append(row)
            print(f"avoid_weight {avoid_weight:g}, apple_bonus {apple_bonus:g}, {name:>10}: return "
                  f"{row['return']:7.1f}, apples {row['apples']:.2f}, touching {row['touching_steps']:.1f} steps, "
                  f"collisions {row['collisions']:.2f} ({row['human_collisions']:.2f} with humans)", flush=True)
    path = pathlib.Path(args.out)
    path.write_text(json.dumps({"episodes": args.episodes, "runs_dir": args.runs_dir, "rows": rows}, indent=1) + "\n")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
