"""The Panda's env step with and without reusing the last step's kinematics, interleaved.

`PandaEnv._step` senses at the new joint angles (`mjx.kinematics` after the physics), so its
next physics step can skip that stage in its first substep (`MjxEnv.physics_step(...,
kinematics_done=True)`; same result, `tests/envs/test_physics_step.py`). This times the whole
wrapped, batched step both ways in one process, alternating `--rounds` times so that the
machine's drift hits both alike, and reports the fastest and the median round of each.

`python -m experiments.bench_kinematics_reuse` → `benchmarks/kinematics_reuse/result.json`.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import time

from experiments.report import with_provenance

ROOT = pathlib.Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", nargs="*", default=["panda_reach_avoid", "panda_avoid", "panda_reach"])
    p.add_argument("--batch", type=int, default=1024)
    p.add_argument("--chunk", type=int, default=20)
    p.add_argument("--rounds", type=int, default=8)
    p.add_argument("--seconds", type=float, default=1.0, help="timed seconds per round and variant")
    p.add_argument("--devices", type=int, default=os.cpu_count() or 1)
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "kinematics_reuse" / "result.json"))
    args = p.parse_args(argv)
    from hrljax.runtime import use_host_devices

    use_host_devices(args.devices)  # before JAX starts its backend

    import jax
    import numpy as np
    from tqdm import tqdm

    import hrljax
    from experiments import batch_shardings
    from hrljax.envs import wrap
    from hrljax.envs.mjx_env import MjxEnv
    from hrljax.io.cache import enable_compilation_cache

    enable_compilation_cache()
    shard, whole = batch_shardings()
    B = args.batch

    def program(env):
        stack = wrap(env, batch_size=B)
        low, high = env.action_bounds.low, env.action_bounds.high

        def chunk(state, key):
            def body(s, k):
                return stack.step(s, jax.random.uniform(k, (B, env.action_size), minval=low, maxval=high)), None
            return jax.lax.scan(body, state, jax.random.split(key, args.chunk))[0]

        step = jax.jit(chunk, in_shardings=(shard, whole), out_shardings=shard, donate_argnums=0)
        state = jax.jit(stack.reset, out_shardings=shard)(jax.random.PRNGKey(0))
        state = step(state, jax.random.PRNGKey(1))
        jax.block_until_ready(state)
        return [step, state]

    results = {"batch": B, "devices": len(jax.local_devices()), "rounds": args.rounds, "envs": {}}
    for name in args.envs:
        progs = {}
        for variant in ("reuse", "no_reuse"):
            env = hrljax.make(name)
            if variant == "no_reuse":  # the base class's plain substeps, whatever the caller asks
                env.physics_step = lambda data, ctrl, kinematics_done=False, env=env: MjxEnv.physics_step(env, data, ctrl)
            progs[variant] = program(env)
        times = {v: [] for v in progs}
        key = jax.random.PRNGKey(2)
        for _ in tqdm(range(args.rounds), desc=name, unit="round"):
            for variant, prog in progs.items():
                calls, t0 = 0, time.perf_counter()
                while time.perf_counter() - t0 < args.seconds or calls < 3:
                    key, sub = jax.random.split(key)
                    prog[1] = prog[0](prog[1], sub)
                    jax.block_until_ready(prog[1])
                    calls += 1
                times[variant].append((time.perf_counter() - t0) / (calls * args.chunk))
        row = {}
        for variant, ts in times.items():
            ts = np.array(ts)
            row[variant] = {"ms_per_batch_step_min": 1e3 * ts.min(), "ms_per_batch_step_median": 1e3 * float(np.median(ts)),
                            "steps_per_s_best": B / ts.min(), "steps_per_s_median": B / float(np.median(ts))}
        row["speedup_best"] = row["reuse"]["steps_per_s_best"] / row["no_reuse"]["steps_per_s_best"]
        row["speedup_median"] = row["reuse"]["steps_per_s_median"] / row["no_reuse"]["steps_per_s_median"]
        results["envs"][name] = row
        print(f"{name}: {row['no_reuse']['steps_per_s_median']:,.0f} → {row['reuse']['steps_per_s_median']:,.0f} "
              f"env steps/s (median round; ×{row['speedup_median']:.2f}; best rounds ×{row['speedup_best']:.2f})")
    out = pathlib.Path(args.out)
    out.write_text(json.dumps(with_provenance("experiments.bench_kinematics_reuse", results), indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
