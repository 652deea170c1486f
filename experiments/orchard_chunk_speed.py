"""Seconds per training chunk of one orchard pipeline stage, seed-vmapped as ``hrljax.train`` runs it.

A check of run speed across code versions: ``python -m experiments.orchard_chunk_speed --chunks 3``
prints one JSON line (the first call, which includes tracing and compiling, then each later chunk's
seconds). Session 31 ran it at two commits in alternating rounds, each in a fresh process with an
empty compilation cache (a ``git worktree`` of the older commit with this file copied in, and
``PYTHONPATH`` pointing at it) → ``benchmarks/logs/orchard_chunk_speed_session31.json``.
"""

from __future__ import annotations

import argparse
import json
import time

import jax

import hrljax
from hrljax.agents.registry import agent
from hrljax.batching import SEED_AXIS
from hrljax.pipelines.orchard import PipelineConfig, stages


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="orchard", help="the stage's env (a flat baseline's: orchard)")
    parser.add_argument("--algo", default="ddpg", help="the stage's algo (ddpg or ppo: those need no workers)")
    parser.add_argument("--chunks", type=int, default=3, help="chunks timed after the first")
    args = parser.parse_args(argv)
    found = [s for s in stages(PipelineConfig()) if s[:2] == (args.env, args.algo)]
    if not found or args.algo not in ("ddpg", "ppo"):
        parser.error(f"no flat pipeline stage {args.env}/{args.algo} (the flat baselines: orchard/ddpg, orchard/ppo)")
    _, algo, seeds, config = found[0]
    trainer = agent(algo)[1](config, hrljax.make(args.env))
    state = jax.jit(jax.vmap(trainer.init))(jax.random.split(jax.random.PRNGKey(0), seeds))
    chunk = jax.jit(jax.vmap(trainer.chunk, axis_name=SEED_AXIS))
    times = []
    for _ in range(1 + args.chunks):
        start = time.perf_counter()
        state, _ = chunk(state)
        jax.block_until_ready(state)
        times.append(time.perf_counter() - start)
    print(json.dumps({"stage": f"{args.env}/{algo}", "seeds": seeds, "chunk_steps": config.chunk_steps,
                      "first_s": times[0], "chunk_s": times[1:]}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
