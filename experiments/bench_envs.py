"""``make bench``: MJX throughput against the MuJoCo C library, for every registered MJCF env.

For each env, on the same compiled model:

(a) the C library: ``mujoco.rollout`` of ``--c-batch`` trajectories with 1 and 2 threads, each
    replaying one env of a random-action MJX rollout of ``--c-steps`` env steps: it starts from
    that env's reset state and replays its controls and, where the model has mocap bodies, their
    poses (``control_spec`` CTRL | MOCAP_POS | MOCAP_QUAT), each held over the env step's
    ``n_frames`` physics steps. So both sides simulate the same scene: the orchard's trunks and
    crates stand where its reset put them and its humans walk (a C side that ran
    every mocap body at its XML default, metres from the robot, was 5–9 % faster on the orchard);
(b) MJX: ``jit(vmap(step))`` of the full env stack (time limit + auto-reset, random actions drawn
    inside the program) at B ∈ {64, 256, 1024, 4096}, the batch sharded over all local devices
    (the Makefile sets one XLA host device per core), as a ``lax.scan`` of ``--chunk`` steps;
(c) compile time of that program, cold (a fresh persistent-cache folder per bench run unless
    ``--warm-cache``).

Throughput is in env (control) steps per second; one env step is ``n_frames`` physics steps on
both sides. The ratio MJX / C-2-threads (``ratio_vs_c_2thread``) is the median of ``--pairs``
paired rounds — MJX at its best batch, then two C rollouts (the better counts), back to back —
because this machine's throughput drifts by ±20 % over minutes: measured minutes apart, the same
model's C figure moved between 190,000 and 262,000 env steps/s. ``ratio_sequential`` keeps the
unpaired quotient.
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
    from experiments import paired_rounds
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
                # what the physics of this step ran with (the env sets the mocap poses before it)
                return (state, key), (state.data.ctrl, state.data.mocap_pos, state.data.mocap_quat)
            (state, key), scene = jax.lax.scan(body, (state, key), None, length=args.chunk)
            return state, scene

        return stack, chunk

    def bench_mjx(env, batch, record: bool):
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
        recorded = None
        if record:  # the first --c-steps env steps after the reset, for the C side to replay
            start = {"qpos": np.asarray(state.data.qpos), "qvel": np.asarray(state.data.qvel)}
            scenes = []
            for _ in range(-(-args.c_steps // args.chunk)):
                key, sub = jax.random.split(key)
                state, scene = compiled(state, sub)
                scenes.append(jax.tree.map(np.asarray, scene))
            recorded = dict(start, **{k: np.concatenate([sc[i] for sc in scenes])[: args.c_steps]
                                      for i, k in enumerate(("ctrl", "mocap_pos", "mocap_quat"))})
        else:
            state, _ = compiled(state, key)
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

        return {"steps_per_s": run(args.seconds), "compile_s": compile_s, "devices": n_dev}, recorded, run

    def bench_c(env, recorded):
        """C rollouts replaying ``recorded``, the scene of :func:`bench_mjx` (:func:`replay_inputs`)."""
        m = env.mj_model
        nb, T = args.c_batch, args.c_steps
        start, ctrl, control_spec = replay_inputs(m, recorded, env.n_frames, nb)
        out, runners = {}, {}
        for nthread in (1, 2):
            datas = [mujoco.MjData(m) for _ in range(nthread)]
            r = rollout.Rollout(nthread=nthread)

            def once(r=r, datas=datas) -> float:
                """Env steps/s of one C rollout of ``nb`` × ``T`` env steps."""
                t0 = time.perf_counter()
                r.rollout([m] * nb, datas, start, ctrl, control_spec=control_spec)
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
        row, recorded = {"n_frames": env.n_frames, "mjx": {}}, None
        runs = {}
        for batch in args.batches:
            bar.set_postfix_str(f"{name} B={batch}")
            # the C side replays the first batch's scene
            row["mjx"][str(batch)], scene, runs[batch] = bench_mjx(env, batch, record=recorded is None)
            recorded = scene if recorded is None else recorded
            bar.update()
        c_rates, c_runners = bench_c(env, recorded)
        row.update(c_rates)
        best_b = max(row["mjx"], key=lambda b: row["mjx"][b]["steps_per_s"])
        row["best_batch"] = int(best_b)
        row["mjx_best_steps_per_s"] = row["mjx"][best_b]["steps_per_s"]
        row["ratio_sequential"] = row["mjx_best_steps_per_s"] / row["c_2thread_steps_per_s"]
        # MJX at its best batch against C on 2 threads
        pairs = paired_rounds(lambda: runs[int(best_b)](args.pair_seconds), c_runners[2][1], args.pairs)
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


def replay_inputs(m, recorded: dict, n_frames: int, nb: int):
    """What ``mujoco.rollout`` needs to replay an MJX rollout's scene on the C library.

    Args:
      m: the env's ``mujoco.MjModel``.
      recorded: ``qpos`` ``[B, nq]`` and ``qvel`` ``[B, nv]`` at the reset; ``ctrl`` ``[T, B, nu]``,
        ``mocap_pos`` ``[T, B, nmocap, 3]`` and ``mocap_quat`` ``[T, B, nmocap, 4]`` that each env step's
        physics ran with.
      n_frames: physics steps per env step; each recorded row is held over them.
      nb: rollouts; rollout ``i`` replays env ``i mod B``.

    Returns:
      ``(initial_state [nb, nstate], control [nb, T * n_frames, ncontrol], control_spec)``, the state
      in ``mjSTATE_FULLPHYSICS`` and the control in ``control_spec``: CTRL, MOCAP_POS and MOCAP_QUAT
      (rollout sets the mocap poses like the controls, every step; a model without mocap bodies
      has none to set).
    """
    import mujoco
    import numpy as np

    S = mujoco.mjtState
    B, T = len(recorded["qpos"]), len(recorded["ctrl"])
    spec = S.mjSTATE_FULLPHYSICS
    d = mujoco.MjData(m)
    state0 = np.zeros((B, mujoco.mj_stateSize(m, spec)))
    for i in range(B):
        d.qpos[:], d.qvel[:] = recorded["qpos"][i], recorded["qvel"][i]
        mujoco.mj_getState(m, d, state0[i], spec)
    control_spec = int(S.mjSTATE_CTRL | S.mjSTATE_MOCAP_POS | S.mjSTATE_MOCAP_QUAT)  # 0 values without mocap
    pieces = [recorded[k] for k in ("ctrl", "mocap_pos", "mocap_quat")]  # mj_getState's order
    # [T, B, ·] -> [B, T * n_frames, ncontrol]
    control = np.concatenate([np.asarray(x).reshape(T, B, -1) for x in pieces], -1).swapaxes(0, 1)
    if control.shape[-1] != mujoco.mj_stateSize(m, control_spec):
        raise ValueError(f"recorded scene has {control.shape[-1]} values per step; control_spec needs "
                         f"{mujoco.mj_stateSize(m, control_spec)}")
    rows = np.arange(nb) % B
    return state0[rows], np.repeat(control[rows], n_frames, axis=1).astype(np.float64), control_spec


if __name__ == "__main__":
    raise SystemExit(main())
