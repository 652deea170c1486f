"""Wall-clock of the full SSG grid for one trained agent on one env → ``benchmarks/ssg/grid_time.json``.

``python -m experiments.ssg.grid_time --env point_maze --agent hiro [--block N] [--devices N]``
(default: one XLA host device per core, as ``make sweep``; ``--devices 1`` for one device →
``grid_time_1device.json``).

The grid (issue 5): 10 noise ε × 4 dependency types, FGSM targeted and non-targeted from the
manager and from the worker at 10 ε, 7 scales, 9 start ranges; 5 instances, 100 episodes per
point. Each family is timed cold (its compile included; run with a fresh
``HRLJAX_CACHE_DIR`` for a cold cache) and again warm (the same compiled program run again).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import time

import jax
import numpy as np

from hrljax.eval import sweep as sw
from hrljax.eval.runs import find_runs, load_run, without_buffers
from hrljax.io.cache import enable_compilation_cache
from hrljax.runtime import use_host_devices

ROOT = pathlib.Path(__file__).resolve().parents[2]
OUT = ROOT / "benchmarks" / "ssg" / "grid_time.json"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="point_maze")
    p.add_argument("--agent", default="hiro")
    p.add_argument("--runs-dir", default=str(ROOT / "runs"))
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--block", type=int, default=None)
    p.add_argument("--out", default=str(OUT))
    p.add_argument("--devices", type=int, default=None, help="XLA host devices (default: one per core)")
    args = p.parse_args(argv)
    use_host_devices(args.devices)
    cache = enable_compilation_cache()
    t_all = time.perf_counter()
    [run_dir] = find_runs(args.runs_dir, args.env, [args.agent])
    loaded = load_run(run_dir)
    t_load = time.perf_counter() - t_all
    config = sw.SweepConfig(episodes=args.episodes, block=args.block)
    state = without_buffers(loaded.state, batch_dims=1)
    key = jax.random.PRNGKey(config.seed)
    families = []
    for family in sw.families(loaded, config):
        program = sw.compile_family(family)
        t0 = time.perf_counter()
        res = sw.run_family(family, state, key, config.block, program=program)
        cold = time.perf_counter() - t0
        t0 = time.perf_counter()
        sw.run_family(family, state, key, config.block, program=program)
        warm = time.perf_counter() - t0
        families.append({"family": family.name, "points": len(family.rows), "cold_s": cold, "warm_s": warm,
                         "episodes": int(np.prod(res.returns.shape)),
                         "mean_length": float(res.lengths.mean())})
        print(f"{family.name:13s} {len(family.rows):3d} points  cold {cold:6.1f} s  warm {warm:6.1f} s", flush=True)
    total_cold = t_load + sum(f["cold_s"] for f in families)
    out = {"machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "jax": jax.__version__,
                       "devices": len(jax.devices())},
           "env": args.env, "agent": args.agent, "run_dir": str(run_dir), "instances": loaded.instances,
           "episodes_per_point": args.episodes, "block": args.block, "cache": str(cache),
           "load_s": t_load, "families": families,
           "points": sum(f["points"] for f in families),
           "total_cold_s": total_cold, "total_warm_s": sum(f["warm_s"] for f in families),
           "wall_s": time.perf_counter() - t_all}
    path = pathlib.Path(args.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"{out['points']} points × {loaded.instances} instances × {args.episodes} episodes: "
          f"{total_cold:.0f} s cold (load {t_load:.0f} s), {out['total_warm_s']:.0f} s warm → {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
