"""Seconds per training chunk of one orchard pipeline stage, seed-vmapped as ``hrljax.train`` runs it.

A check of run speed across code versions: ``python -m experiments.orchard_chunk_speed --chunks 3``
prints one JSON line (the first call, which includes tracing and compiling, then each later chunk's
seconds). Session 31 ran it at two commits in alternating rounds, each in a fresh process with an
empty compilation cache (a ``git worktree`` of the older commit with this file copied in, and
``PYTHONPATH`` pointing at it) → ``benchmarks/logs/orchard_chunk_speed_session31.json``.

``--parts`` asks where a flat DDPG chunk's time goes (session 32 →
``benchmarks/orchard_chunk_parts.json``), each part timed as the best of ``--chunks`` calls after
its first:

* ``env``: the stage's wrapped env stack alone (time limit, auto-reset, ``num_envs`` envs, the
  seed vmap), stepped with uniform random actions for one chunk's env steps;
* ``chunk_updates_1`` and ``chunk``: the stage's whole chunk with 1 update per vectorised step and
  with its own ``updates_per_step``; their difference over the extra updates is one update's cost
  inside the chunk;
* ``update``: the DDPG learner's update alone (:func:`hrljax.agents.ddpg.learner.make_learner`),
  seed-vmapped, on a fixed batch of the stage's size, with XLA's count of its floating-point
  operations (``cost_analysis``, one update) and the rate that gives;
* ``matmul``: a bare seed-batched ``[seeds, batch, hidden] @ [seeds, hidden, hidden]`` with a tanh,
  scanned: the rate XLA reaches on this CPU for the network's largest layer, as a reference.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import time

import jax
import jax.numpy as jnp

import hrljax
from hrljax.agents.registry import agent
from hrljax.batching import SEED_AXIS
from hrljax.pipelines.orchard import PipelineConfig, stages

ROOT = pathlib.Path(__file__).resolve().parents[1]
MATMUL_STEPS = 2_000
"""Scanned matmuls per timed call of the ``matmul`` part."""
UPDATE_STEPS = 500
"""Scanned updates per timed call of the ``update`` part."""


def timed(fn, *args, calls: int) -> tuple[float, list[float]]:
    """``fn(*args)`` once (trace, compile, run: the first seconds), then ``calls`` more (seconds each)."""
    times = []
    for _ in range(1 + calls):
        start = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - start)
    return times[0], times[1:]


def chunk_seconds(algo: str, seeds: int, config, env, calls: int) -> dict:
    """The stage's chunk, seed-vmapped from a fresh init: first call and later chunks [s]."""
    trainer = agent(algo)[1](config, env)
    state = jax.jit(jax.vmap(trainer.init))(jax.random.split(jax.random.PRNGKey(0), seeds))
    chunk = jax.jit(jax.vmap(trainer.chunk, axis_name=SEED_AXIS))
    times = []
    for _ in range(1 + calls):
        start = time.perf_counter()
        state, _ = chunk(state)
        jax.block_until_ready(state)
        times.append(time.perf_counter() - start)
    return {"first_s": times[0], "chunk_s": times[1:]}


def parts(seeds: int, config, env, calls: int) -> dict:
    """The five parts of the module docstring, for a flat DDPG stage's ``config`` on ``env``."""
    from hrljax.agents.common.replay import Transition
    from hrljax.agents.ddpg.learner import make_learner

    out = {}
    steps = config.chunk_steps // config.num_envs
    keys = jax.random.split(jax.random.PRNGKey(0), seeds)

    stack = hrljax.wrap(env, batch_size=config.num_envs)

    def rollout(key):
        def body(state, k):
            action = jax.random.uniform(k, (config.num_envs, env.action_size), minval=-1.0, maxval=1.0)
            return stack.step(state, action), None
        state, _ = jax.lax.scan(body, stack.reset(key), jax.random.split(key, steps))
        return state

    first, later = timed(jax.jit(jax.vmap(rollout, axis_name=SEED_AXIS)), keys, calls=calls)
    out["env"] = {"first_s": first, "chunk_s": later}
    out["chunk_updates_1"] = chunk_seconds("ddpg", seeds, dataclasses.replace(config, updates_per_step=1), env, calls)
    out["chunk"] = chunk_seconds("ddpg", seeds, config, env, calls)

    obs_dim, act_dim, batch = env.observation_size, env.action_size, config.batch_size
    learner = make_learner(config, obs_dim, act_dim)

    def updates(ls, key):
        k_obs, k_act, k_rew, k_next = jax.random.split(key, 4)
        fixed = Transition(obs=jax.random.normal(k_obs, (batch, obs_dim)),
                           action=jax.random.uniform(k_act, (batch, act_dim), minval=-1.0, maxval=1.0),
                           reward=jax.random.normal(k_rew, (batch,)), terminal=jnp.zeros((batch,)),
                           next_obs=jax.random.normal(k_next, (batch, obs_dim)))
        def body(ls, k):
            ls, logs = learner.update(ls, fixed, k)
            return ls, logs["q"]
        return jax.lax.scan(body, ls, jax.random.split(key, UPDATE_STEPS))

    ls = jax.vmap(learner.init)(keys)
    compiled = jax.jit(jax.vmap(updates, axis_name=SEED_AXIS)).lower(ls, keys).compile()
    cost = compiled.cost_analysis()
    flops = float((cost[0] if isinstance(cost, list) else cost)["flops"])  # the scan body: one update
    _, later = timed(compiled, ls, keys, calls=calls)
    ms = 1e3 * min(later) / UPDATE_STEPS
    out["update"] = {"ms_per_update": ms, "mflop_per_update": flops / 1e6, "gflop_per_s": flops / ms / 1e6,
                     "seeds": seeds, "batch_size": batch, "obs_dim": obs_dim, "act_dim": act_dim,
                     "critic_hidden": list(config.critic_hidden), "actor_hidden": list(config.actor_hidden)}

    hidden = config.critic_hidden[0]
    x = jax.random.normal(jax.random.PRNGKey(1), (seeds, batch, hidden))
    w = jax.random.normal(jax.random.PRNGKey(2), (seeds, hidden, hidden)) / hidden ** 0.5

    def matmuls(x, w):
        return jax.lax.scan(lambda c, _: (jnp.tanh(jnp.einsum("sbh,shk->sbk", c, w)), None), x, None,
                            length=MATMUL_STEPS)[0]

    _, later = timed(jax.jit(matmuls), x, w, calls=calls)
    flops = 2.0 * seeds * batch * hidden * hidden * MATMUL_STEPS
    out["matmul"] = {"shape": [seeds, batch, hidden, hidden], "gflop_per_s": flops / min(later) / 1e9}

    best = {name: min(out[name]["chunk_s"]) for name in ("env", "chunk_updates_1", "chunk")}
    extra = config.updates_per_step - 1
    per_update = (best["chunk"] - best["chunk_updates_1"]) / extra if extra else float("nan")
    out["summary"] = {
        "best_chunk_s": best,
        "one_update_per_step_in_chunk_s": per_update,
        "updates_share_of_chunk": config.updates_per_step * per_update / best["chunk"],
        "env_share_of_chunk": best["env"] / best["chunk"],
        "update_ms_in_chunk": 1e3 * per_update / steps,
    }
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="orchard", help="the stage's env (a flat baseline's: orchard)")
    parser.add_argument("--algo", default="ddpg", help="the stage's algo (ddpg or ppo: those need no workers)")
    parser.add_argument("--chunks", type=int, default=3, help="chunks (calls) timed after the first")
    parser.add_argument("--parts", action="store_true", help="where a flat DDPG chunk's time goes (module docstring)")
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "orchard_chunk_parts.json"),
                        help="with --parts: the JSON file written")
    args = parser.parse_args(argv)
    found = [s for s in stages(PipelineConfig()) if s[:2] == (args.env, args.algo)]
    if not found or args.algo not in ("ddpg", "ppo"):
        parser.error(f"no flat pipeline stage {args.env}/{args.algo} (the flat baselines: orchard/ddpg, orchard/ppo)")
    if args.parts and args.algo != "ddpg":
        parser.error(f"--parts times a DDPG learner's update; --algo {args.algo} has none")
    if args.chunks < 1:
        parser.error(f"--chunks {args.chunks}: expected >= 1")
    _, algo, seeds, config = found[0]
    env = hrljax.make(args.env)
    if not args.parts:
        print(json.dumps({"stage": f"{args.env}/{algo}", "seeds": seeds, "chunk_steps": config.chunk_steps,
                          **chunk_seconds(algo, seeds, config, env, args.chunks)}))
        return 0
    result = {"command": "python -m experiments.orchard_chunk_speed --parts"
                         + (f" --chunks {args.chunks}" if args.chunks != 3 else ""),
              "stage": f"{args.env}/{algo}", "seeds": seeds, "num_envs": config.num_envs,
              "chunk_steps": config.chunk_steps, "updates_per_step": config.updates_per_step,
              "cpus": os.cpu_count(), "jax": jax.__version__, "devices": jax.device_count(),
              **parts(seeds, config, env, args.chunks)}
    pathlib.Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result["summary"], indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
