"""Where an MJX env step's time goes, by ablation (`make profile`) → `benchmarks/envs/profile.json`.

For each MJCF env at one batch size (sharded over all host devices, as in `make bench`) it
times the same `lax.scan` of steps with parts of the pipeline switched off:

* `env`: the full stack (time limit, auto-reset, reward, observation, physics);
* `physics`: `n_frames` × `mjx.step` only, random controls;
* `no_solver`: physics with the constraint solver off (collision detection still runs);
* `no_contacts`: physics with contacts off (joint limits still solved);
* `smooth`: physics with contacts and constraints off (kinematics, inertia, integration).

Differences between rows attribute time to env logic, the solver, collision detection and
smooth dynamics. Times are milliseconds per env step for the whole batch, and env steps/s.

`stages` then times each stage of one `mjx.step` alone (`mjx.kinematics`,
`hrljax.envs.mjx_env.FORWARD_STAGES`, the solver, the integrator), each as a scan of its
own, on the batch's physics data after the env's reset: milliseconds per *physics* step for the
whole batch. Their sum exceeds one fused `mjx.step` (XLA fuses across stage boundaries), so
read them as shares. `model` records the sizes they scale with: bodies, geoms, degrees of
freedom, the contacts MJX evaluates every step (it has no broad phase: every listed pair, near or
far) and the constraint rows.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import pathlib
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", nargs="*", default=None)
    p.add_argument("--batch", type=int, default=1024)
    p.add_argument("--chunk", type=int, default=20)
    p.add_argument("--seconds", type=float, default=2.0)
    p.add_argument("--devices", type=int, default=os.cpu_count() or 1)
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "envs" / "profile.json"))
    args = p.parse_args(argv)
    from hrljax.runtime import use_host_devices

    use_host_devices(args.devices)  # before JAX starts its backend

    import jax
    import mujoco
    import numpy as np
    from mujoco import mjx

    import hrljax
    from experiments import batch_shardings
    from hrljax.envs import wrap
    from hrljax.io.cache import enable_compilation_cache

    enable_compilation_cache()
    shard, whole = batch_shardings()
    B = args.batch
    bit = mujoco.mjtDisableBit

    def timed(fn, state):
        step = jax.jit(fn, in_shardings=(shard, whole), out_shardings=shard, donate_argnums=0)
        key = jax.random.PRNGKey(1)
        state = step(state, key)
        jax.block_until_ready(state)
        calls, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < args.seconds or calls < 3:
            key, sub = jax.random.split(key)
            state = step(state, sub)
            jax.block_until_ready(state)
            calls += 1
        per_step = (time.perf_counter() - t0) / (calls * args.chunk)
        return {"ms_per_batch_step": 1e3 * per_step, "steps_per_s": B / per_step}

    def scan(step_one):
        def chunk(state, key):
            def body(s, k):
                return step_one(s, k), None
            return jax.lax.scan(body, state, jax.random.split(key, args.chunk))[0]
        return chunk

    results = {"batch": B, "devices": len(jax.local_devices()), "envs": {}}
    def stage_times(env, data) -> dict:
        """ms per physics step of each stage of `mjx.step` alone, on `data` [B]."""
        from hrljax.envs.mjx_env import FORWARD_STAGES, integrate, solve

        m = env.mjx_model
        stages = [("kinematics", mjx.kinematics)] + [(f.__name__, f) for f in FORWARD_STAGES] + [
            ("solve", solve), ("integrate", integrate)]
        out = {}
        for label, fn in stages:
            one = jax.jit(jax.vmap(lambda d, fn=fn: fn(m, d)), out_shardings=shard)
            after = one(data)  # the next stage sees what this one computed
            out[label] = timed(scan(lambda d, k, one=one: one(d)), data)["ms_per_batch_step"]  # donates data
            data = after
        return out

    for name in args.envs or hrljax.registered(mjx_only=True, bench_only=True):
        env = hrljax.make(name)
        stack = wrap(env, batch_size=B)
        low, high = env.action_bounds.low, env.action_bounds.high
        row = {}
        state = jax.jit(stack.reset, out_shardings=shard)(jax.random.PRNGKey(0))
        row["env"] = timed(scan(lambda s, k: stack.step(
            s, jax.random.uniform(k, (B, env.action_size), minval=low, maxval=high))), state)
        ctrl_scale = 1.0 / env.dt  # ~ one metre per control step: contacts happen
        for label, flags in [("physics", 0), ("no_solver", bit.mjDSBL_CONSTRAINT),
                             ("no_contacts", bit.mjDSBL_CONTACT),
                             ("smooth", bit.mjDSBL_CONTACT | bit.mjDSBL_CONSTRAINT)]:
            m = copy.copy(env.mj_model)
            m.opt.disableflags = m.opt.disableflags | flags
            ablated = copy.copy(env)  # the env's own physics_step, on the ablated model
            ablated.mjx_model = mjx.put_model(m)

            def physics(d, k, ablated=ablated, nu=m.nu):
                ctrl = jax.random.uniform(k, (B, nu), minval=-ctrl_scale, maxval=ctrl_scale)
                return jax.vmap(ablated.physics_step)(d, ctrl)

            data = jax.device_put(jax.vmap(lambda _: mjx.make_data(ablated.mjx_model))(np.arange(B)), shard)
            row[label] = timed(scan(physics), data)
        data = jax.jit(jax.vmap(env.reset), out_shardings=shard)(jax.random.split(jax.random.PRNGKey(2), B)).data
        row["stages"] = stage_times(env, data)
        mm = env.mj_model
        row["model"] = {"nbody": mm.nbody, "ngeom": mm.ngeom, "nv": mm.nv, "nmocap": mm.nmocap,
                        "contacts": int(data._impl.contact.dist.shape[-1]), "constraint_rows": int(data._impl.efc_J.shape[-2])}
        results["envs"][name] = row
        print(f"{name}: " + ", ".join(f"{k} {row[k]['ms_per_batch_step']:.2f} ms" for k in (
            "env", "physics", "no_solver", "no_contacts", "smooth")))
        print("  stages (ms per physics step): " + ", ".join(f"{k} {v:.2f}" for k, v in row["stages"].items()))
        print(f"  model: {row['model']}")
    out = pathlib.Path(args.out)
    if args.envs and out.exists():  # a partial profile keeps the other envs' rows (same batch only)
        old = json.loads(out.read_text())
        if old.get("batch") == B:
            results["envs"] = {**old.get("envs", {}), **results["envs"]}
    out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
