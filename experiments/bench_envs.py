"""``make bench``: MJX throughput against the MuJoCo C library, for every registered MJCF env.

For each env, on the same compiled model:

(a) the C library: ``mujoco.rollout`` over ``--c-batch`` initial states with 1 and 2 threads,
    replaying controls recorded from a random-action MJX rollout of the env (so both sides drive
    the same actuators with the same kind of signal);
(b) MJX: ``jit(vmap(step))`` of the full env stack (time limit + auto-reset, random actions drawn
    inside the program) at B ∈ {64, 256, 1024, 4096}, the batch sharded over all local devices
    (the Makefile sets one XLA host device per core), as a ``lax.scan`` of ``--chunk`` steps;
(c) compile time of that program, cold (a fresh persistent-cache folder per bench run unless
    ``--warm-cache``).

Throughput is in env (control) steps per second; one env step is ``n_frames`` physics steps on
both sides. The ratio MJX / C-2-threads (``ratio_vs_c_2thread``) is the median of ``--pairs``
paired rounds — MJX at its best batch, then one C rollout, back to back — because this machine's
throughput drifts by ±20 % over minutes: measured minutes apart, the same model's C figure moved
between 190,000 and 262,000 env steps/s. ``ratio_sequential`` keeps the unpaired quotient.
Prints a table and writes ``benchmarks/envs.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _parse(argv):
    p = argparse.ArgumentParser(description="MJX vs MuJoCo C throughput per registered MJCF env")
    p.add_argument("--envs", nargs="*", default=None, help="env names (default: every MJX env)")
    p.add_argument("--batches", nargs="*", type=int, default=[64, 256, 1024, 4096])
    p.add_argument("--chunk", type=int, default=20, help="env steps per jitted call")
    p.add_argument("--seconds", type=float, default=2.0, help="minimum timed run per point")
    p.add_argument("--c-batch", type=int, default=256, help="initial states per C rollout")
    p.add_argument("--c-steps", type=int, default=200, help="env steps per C rollout")
    p.add_argument("--devices", type=int, default=os.cpu_count() or 1,
                   help="XLA host devices to shard the batch over (set before JAX starts)")
    p.add_argument("--pairs", type=int, default=7, help="paired MJX/C rounds for the ratio (median)")
    p.add_argument("--pair-seconds", type=float, default=1.0, help="MJX seconds per paired round")
    p.add_argument("--warm-cache", action="store_true", help="reuse $HRLJAX_CACHE_DIR (compile times then cached)")
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "envs.json"))
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = _parse(argv)
    from hrljax.runtime import use_host_devices

    use_host_devices(args.devices)  # before JAX starts its backend

    import jax
    import mujoco
    import numpy as np
    from jax.sharding import Mesh, NamedSharding, PartitionSpec
    from mujoco import rollout
    from tqdm import tqdm

    import hrljax
    from hrljax.envs import wrap
    from hrljax.io.cache import enable_compilation_cache

    cache = enable_compilation_cache(None if args.warm_cache else tempfile.mkdtemp(prefix="hrljax-bench-"))
    devices = jax.local_devices()
    mesh = Mesh(np.array(devices), ("batch",))
    shard = NamedSharding(mesh, PartitionSpec("batch"))
    names = args.envs or hrljax.registered(mjx_only=True, bench_only=True)

    def mjx_program(env, batch):
        stack = wrap(env, batch_size=batch)
        low, high = env.action_bounds.low, env.action_bounds.high

        def chunk(state, key):
            def body(carry, _):
                state, key = carry
                key, sub = jax.random.split(key)
                action = jax.random.uniform(sub, (batch, env.action_size), minval=low, maxval=high)
                state = stack.step(state, action)
                return (state, key), state.data.ctrl
            (state, key), ctrl = jax.lax.scan(body, (state, key), None, length=args.chunk)
            return state, ctrl

        return stack, chunk

    def bench_mjx(env, batch):
        stack, chunk = mjx_program(env, batch)
        n_dev = len(devices) if batch % len(devices) == 0 else 1
        sharding = shard if n_dev > 1 else None
        state = jax.jit(stack.reset, out_shardings=sharding)(jax.random.PRNGKey(0))
        key = jax.random.PRNGKey(1)
        if sharding is None:
            step = jax.jit(chunk, donate_argnums=0)
        else:  # pin every state leaf (zero-size ones too) to the batch axis, in and out
            whole = NamedSharding(mesh, PartitionSpec())
            step = jax.jit(chunk, in_shardings=(sharding, whole), out_shardings=(sharding, whole),
                           donate_argnums=0)
        t0 = time.perf_counter()
        compiled = step.lower(state, key).compile()
        compile_s = time.perf_counter() - t0
        state, ctrl = compiled(state, key)
        jax.block_until_ready(state)
        held = {"state": state, "key": key}

        def run(seconds: float) -> float:
            """Env steps/s over at least ``seconds`` of chunks (the program stays compiled)."""
            calls, t0 = 0, time.perf_counter()
            while time.perf_counter() - t0 < seconds or calls < 3:
                held["key"], sub = jax.random.split(held["key"])
                held["state"], _ = compiled(held["state"], sub)
                jax.block_until_ready(held["state"].obs)
                calls += 1
            return calls * args.chunk * batch / (time.perf_counter() - t0)

        return {"steps_per_s": run(args.seconds), "compile_s": compile_s, "devices": n_dev}, np.asarray(ctrl), run

    def bench_c(env, ctrl_per_env_step):
        m = env.mj_model
        d = mujoco.MjData(m)
        # start from the env's own reset (its layout: obstacles, mocap bodies), not the XML defaults
        first = jax.jit(env.reset)(jax.random.PRNGKey(0)).data
        d.qpos[:], d.qvel[:] = np.asarray(first.qpos), np.asarray(first.qvel)
        if m.nmocap:
            d.mocap_pos[:], d.mocap_quat[:] = np.asarray(first.mocap_pos), np.asarray(first.mocap_quat)
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        state0 = np.zeros(mujoco.mj_stateSize(m, spec))
        mujoco.mj_getState(m, d, state0, spec)
        nb, T = args.c_batch, args.c_steps
        # ctrl_per_env_step: [chunk, B, nu] recorded from MJX; tile to [nb, T * n_frames, nu].
        src = np.swapaxes(ctrl_per_env_step, 0, 1).reshape(-1, m.nu)
        reps = int(np.ceil(nb * T / len(src)))
        ctrl = np.tile(src, (reps, 1))[: nb * T].reshape(nb, T, m.nu)
        ctrl = np.repeat(ctrl, env.n_frames, axis=1)
        out, runners = {}, {}
        for nthread in (1, 2):
            datas = [mujoco.MjData(m) for _ in range(nthread)]
            r = rollout.Rollout(nthread=nthread)
            start = np.tile(state0, (nb, 1))

            def once(r=r, datas=datas, start=start) -> float:
                """Env steps/s of one C rollout of ``nb`` × ``T`` env steps."""
                t0 = time.perf_counter()
                r.rollout([m] * nb, datas, start, ctrl)
                return nb * T / (time.perf_counter() - t0)

            once()  # warm-up
            out[f"c_{nthread}thread_steps_per_s"] = max(once() for _ in range(3))
            runners[nthread] = (r, once)
        return out, runners

    results = {
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": sys.version.split()[0],
                    "jax": jax.__version__, "mujoco": mujoco.__version__, "xla_devices": len(devices)},
        "settings": {"chunk": args.chunk, "batches": args.batches, "c_batch": args.c_batch,
                     "c_steps": args.c_steps, "cache": str(cache), "warm_cache": args.warm_cache},
        "envs": {},
    }
    bar = tqdm(total=len(names) * len(args.batches), desc="bench", unit="point")
    for name in names:
        env = hrljax.make(name)
        row, ctrl = {"n_frames": env.n_frames, "mjx": {}}, None
        runs = {}
        for batch in args.batches:
            bar.set_postfix_str(f"{name} B={batch}")
            row["mjx"][str(batch)], ctrl_b, runs[batch] = bench_mjx(env, batch)
            ctrl = ctrl_b if ctrl is None else ctrl
            bar.update()
        c_rates, c_runners = bench_c(env, ctrl)
        row.update(c_rates)
        best_b = max(row["mjx"], key=lambda b: row["mjx"][b]["steps_per_s"])
        row["best_batch"] = int(best_b)
        row["mjx_best_steps_per_s"] = row["mjx"][best_b]["steps_per_s"]
        row["ratio_sequential"] = row["mjx_best_steps_per_s"] / row["c_2thread_steps_per_s"]
        # paired rounds: MJX at its best batch, then C on 2 threads, back to back, so that the
        # machine's drift (this VM's throughput moves by ±20 % over minutes) hits both alike
        pairs = [(runs[int(best_b)](args.pair_seconds), c_runners[2][1]()) for _ in range(args.pairs)]
        ratios = [a / c for a, c in pairs]
        row["paired"] = {"mjx_steps_per_s": [a for a, _ in pairs], "c_2thread_steps_per_s": [c for _, c in pairs],
                         "ratios": ratios}
        row["ratio_vs_c_2thread"] = float(np.median(ratios))
        for r, _ in c_runners.values():
            r.close()
        row["max_compile_s"] = max(v["compile_s"] for v in row["mjx"].values())
        results["envs"][name] = row
    bar.close()

    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if args.envs and out.exists():  # a partial bench keeps the other envs' rows (each row is self-contained)
        for name, row in json.loads(out.read_text()).get("envs", {}).items():
            results["envs"].setdefault(name, row)
    out.write_text(json.dumps(results, indent=2) + "\n")
    head = f"{'env':<14}{'C 1thr':>11}{'C 2thr':>11}" + "".join(f"{'B=' + str(b):>11}" for b in args.batches)
    print(f"\nenv steps/s ({len(devices)} XLA host devices; MJX/C2: best MJX over the C run, paired: "
          f"median of {args.pairs} paired rounds)\n" + head
          + f"{'MJX/C2':>8}{'paired':>8}{'compile':>9}")
    for name, row in results["envs"].items():
        cells = "".join(f"{row['mjx'][str(b)]['steps_per_s']:>11,.0f}" for b in args.batches)
        print(f"{name:<14}{row['c_1thread_steps_per_s']:>11,.0f}{row['c_2thread_steps_per_s']:>11,.0f}{cells}"
              f"{row.get('ratio_sequential', row['ratio_vs_c_2thread']):>8.2f}{row['ratio_vs_c_2thread']:>8.2f}"
              f"{row['max_compile_s']:>8.1f}s")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
