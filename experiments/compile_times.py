"""Compile time and steady throughput of agent chunks on PointMaze → `benchmarks/compile/result.json`.

`python -m experiments.compile_times [--algos ppo td3] [--devices 1 2]`

Each case runs in a fresh process (XLA flags and the device count are fixed when JAX starts)
with the compilation cache off, so every compile is cold:

* `xla_defaults`: hrljax's XLA settings (`hrljax.runtime`) on, or off
  (`HRLJAX_XLA_DEFAULTS=0`) to show what they buy;
* `devices`: 1 or 2 host devices; with 2 the env batch is sharded (`VmapWrapper`).

Configs: PPO as `experiments/ppo_vs_brax.py` (256 envs × 32 steps, 8 minibatches, 4 epochs,
one chunk = 10 iterations = 81,920 steps); TD3 as `experiments/point_maze_td3.py` (16 envs,
2×128 networks, batch 64, 4 updates per env step, chunk 8,000 steps).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys

from experiments.report import with_provenance

ROOT = pathlib.Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time
import jax
import hrljax
from hrljax.agents.ppo import PPOConfig
from hrljax.agents.registry import agent
from hrljax.agents.td3 import TD3Config


algo = sys.argv[1]
configs = {
    "ppo": PPOConfig(num_envs=256, num_steps=32, total_steps=81_920, chunk_steps=81_920,
                     num_minibatches=8, update_epochs=4, anneal_lr=False),
    "td3": TD3Config(num_envs=16, total_steps=8_000, chunk_steps=8_000, learning_starts=0, batch_size=64,
                     buffer_size=100_000, actor_hidden=(128, 128), critic_hidden=(128, 128), updates_per_step=4),
}
config = configs[algo]
trainer = agent(algo)[1](config, hrljax.make("point_maze"))
state = jax.jit(trainer.init)(jax.random.PRNGKey(0))
shardings = jax.tree.map(lambda x: x.sharding, state)
chunk = jax.jit(trainer.chunk, out_shardings=(shardings, None)) if len(jax.devices()) > 1 else jax.jit(trainer.chunk)
t0 = time.perf_counter()
compiled = chunk.lower(state).compile()
compile_s = time.perf_counter() - t0
state, _ = compiled(state)
jax.block_until_ready(state)
t0 = time.perf_counter()
state, _ = compiled(state)
jax.block_until_ready(state)
run_s = time.perf_counter() - t0
print("RESULT" + json.dumps({"compile_s": compile_s, "chunk_s": run_s,
                             "env_steps_per_s": config.chunk_steps / run_s, "devices": len(jax.devices())}))
"""


def case(algo: str, defaults: bool, devices: int) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "HRLJAX_CACHE_DIR")}
    env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={devices}"
    env["HRLJAX_XLA_DEFAULTS"] = "1" if defaults else "0"
    proc = subprocess.run([sys.executable, "-c", CHILD, algo], env=env, capture_output=True, text=True, cwd=ROOT)
    if proc.returncode:
        raise RuntimeError(f"{algo} defaults={defaults} devices={devices} failed:\n{proc.stderr[-2000:]}")
    line = next(x for x in proc.stdout.splitlines() if x.startswith("RESULT"))
    return {"algo": algo, "xla_defaults": defaults, **json.loads(line[len("RESULT"):])}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--algos", nargs="+", default=["ppo", "td3"])
    p.add_argument("--devices", nargs="+", type=int, default=[1, 2])
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "compile" / "result.json"))
    args = p.parse_args(argv)
    rows = []
    for algo in args.algos:
        for defaults in (False, True):
            for devices in args.devices if defaults else [1]:
                row = case(algo, defaults, devices)
                rows.append(row)
                print(f"{algo:4s} xla_defaults={defaults!s:5s} devices={devices}  compile {row['compile_s']:7.1f} s  "
                      f"{row['env_steps_per_s']:9.0f} env steps/s", flush=True)
    pathlib.Path(args.out).write_text(json.dumps(with_provenance("experiments.compile_times", {"env": "point_maze", "rows": rows}), indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
