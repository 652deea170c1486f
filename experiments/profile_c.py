"""Where a C-backend env step's time goes (`make profile`) → `benchmarks/envs/profile_c.json`.

For each MJCF env at one batch size, from the same reset states with random controls, each row
adds one layer of the C backend's path (`hrljax.envs.physics.CPhysics`, docs/backends.md) to the
one before:

* `c_rollout`: `mujoco.rollout` of `n_frames` substeps on the env's own model — the C library
  alone, threaded over the cores, outputs preallocated;
* `c_sensors`: the same on the backend's model, whose appended frame sensors return the
  kinematics the envs read;
* `host_step`: `CPhysics.host_step` called from numpy — adds the conversions around the rollout
  (float32 ↔ float64, the state and control arrays, the warm start, the non-finite check);
* `callback`: a jitted `lax.scan` of `vmap(CPhysics.step)` — adds `jax.pure_callback`'s transfer
  between the program and the host, and unpacking the frames into `mjx.Data`;
* `env`: the full env stack (time limit, auto-reset, reward, observation, contacts and skin
  distances in JAX) on `physics="c"`.

The differences between consecutive rows are the share of C physics, frame sensors, host-side
conversion, callback transfer and env logic. Milliseconds per env step for the whole batch, and
env steps/s, each the median of `--rounds` interleaved rounds; one device (the callback threads
the batch itself).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
ROWS = ("c_rollout", "c_sensors", "host_step", "callback", "env")


def _seconds_per_call(call, seconds: float) -> float:
    """Mean seconds of `call()` over a run of ≥ `seconds` (≥ 3 calls)."""
    calls, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds or calls < 3:
        call()
        calls += 1
    return (time.perf_counter() - t0) / calls


def interleaved(calls: dict, steps: dict, batch: int, seconds: float, rounds: int) -> dict:
    """Times every `calls[label]()` (`steps[label]` env steps of `batch` envs a call) in `rounds`
    interleaved rounds of ≥ `seconds` each, so this machine's drift (±20 % over minutes) hits all
    rows alike; each row is its median round: `{"ms_per_batch_step", "steps_per_s"}`."""
    for call in calls.values():
        call()  # compile and warm up
    times = {label: [] for label in calls}
    for _ in range(rounds):
        for label, call in calls.items():
            times[label].append(_seconds_per_call(call, seconds) / steps[label])
    out = {}
    for label, ts in times.items():
        per_step = sorted(ts)[len(ts) // 2]
        out[label] = {"ms_per_batch_step": 1e3 * per_step, "steps_per_s": batch / per_step}
    return out


def profile_env(name: str, batch: int, chunk: int, seconds: float, rounds: int) -> dict:
    """The `ROWS` of env `name` at `batch` envs (module docstring)."""
    import jax
    import mujoco
    import numpy as np
    from mujoco import rollout

    import hrljax
    from hrljax.envs import wrap

    env = hrljax.make(name, physics="c")
    cphys, stack = env._c, wrap(env, batch_size=batch)
    state = jax.jit(stack.reset)(jax.random.PRNGKey(0))
    d = jax.tree.map(np.asarray, state.data)
    low, high = np.asarray(env.action_bounds.low), np.asarray(env.action_bounds.high)
    rng = np.random.default_rng(0)
    ctrl = rng.uniform(-1.0, 1.0, (batch, env.mj_model.nu)).astype(np.float32)
    calls = {}
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS  # time, qpos, qvel, act
    for label, model in (("c_rollout", env.mj_model), ("c_sensors", cphys.model)):
        datas = [mujoco.MjData(model) for _ in range(cphys.nthread)]
        x0 = np.zeros((batch, mujoco.mj_stateSize(model, full)))
        x0[:, 1:1 + model.nq], x0[:, 1 + model.nq:1 + model.nq + model.nv] = d.qpos, d.qvel
        scene = [ctrl] + ([d.mocap_pos.reshape(batch, -1), d.mocap_quat.reshape(batch, -1)] if model.nmocap else [])
        u = np.ascontiguousarray(np.repeat(np.concatenate(scene, 1)[:, None].astype(np.float64), cphys.n_frames, 1))
        out_state = np.zeros((batch, cphys.n_frames, x0.shape[1]))
        out_sens = np.zeros((batch, cphys.n_frames, model.nsensordata))
        calls[label] = (lambda m=model, ds=datas, x0=x0, u=u, s=out_state, z=out_sens: rollout.rollout(
            m, ds, x0, u, control_spec=cphys._spec, state=s, sensordata=z, persistent_pool=True))
    fields = (d.time, d.qpos, d.qvel, d.act, d.qacc_warmstart, ctrl, d.mocap_pos, d.mocap_quat)
    packed = np.concatenate([np.asarray(x, np.float32).reshape(batch, -1) for x in fields], 1)
    calls["host_step"] = lambda: cphys.host_step(packed)

    def scan(step_one):
        def run(s, key):
            return jax.lax.scan(lambda c, k: (step_one(c, k), None), s, jax.random.split(key, chunk))[0]
        return jax.jit(run, donate_argnums=0)

    def repeated(program, s):
        box = [s, jax.random.PRNGKey(1)]

        def call():
            box[1], sub = jax.random.split(box[1])
            box[0] = jax.block_until_ready(program(box[0], sub))
        return call

    physics = scan(lambda data, k: jax.vmap(cphys.step)(
        data, jax.random.uniform(k, (batch, env.mj_model.nu), minval=-1.0, maxval=1.0)))
    calls["callback"] = repeated(physics, state.data)
    env_step = scan(lambda s, k: stack.step(s, jax.random.uniform(k, (batch, env.action_size), minval=low,
                                                                  maxval=high)))
    calls["env"] = repeated(env_step, jax.jit(stack.reset)(jax.random.PRNGKey(0)))
    row = interleaved(calls, {k: 1 if k in ("c_rollout", "c_sensors", "host_step") else chunk for k in calls},
                      batch, seconds, rounds)
    ms = [row[k]["ms_per_batch_step"] for k in ROWS]
    row["share"] = dict(zip(("c_physics", "frame_sensors", "host_conversion", "callback_transfer", "env_logic"),
                            [ms[0] / ms[-1]] + [(b - a) / ms[-1] for a, b in zip(ms, ms[1:])]))
    row["model"] = {"nbody": env.mj_model.nbody, "nsite": env.mj_model.nsite, "nq": env.mj_model.nq,
                    "n_frames": cphys.n_frames, "nthread": cphys.nthread}
    return row


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", nargs="*", default=None, help="env names (default: every bench env)")
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--chunk", type=int, default=20, help="env steps per jitted call")
    p.add_argument("--seconds", type=float, default=0.5, help="minimum timed run per row and round")
    p.add_argument("--rounds", type=int, default=5, help="interleaved rounds; each row is its median")
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "envs" / "profile_c.json"))
    args = p.parse_args(argv)

    import hrljax
    from experiments.report import with_provenance
    from hrljax.io.cache import enable_compilation_cache

    enable_compilation_cache()
    out = pathlib.Path(args.out)
    old = json.loads(out.read_text()) if args.envs and out.exists() else {}
    results = with_provenance("experiments.profile_c", {"batch": args.batch, "chunk": args.chunk, "envs": {}})
    if old.get("batch") == args.batch:  # a partial profile keeps the other envs' rows
        results["envs"] = old.get("envs", {})
    for name in args.envs or hrljax.registered(mjx_only=True, bench_only=True):
        row = results["envs"][name] = profile_env(name, args.batch, args.chunk, args.seconds, args.rounds)
        print(f"{name}: " + ", ".join(f"{k} {row[k]['ms_per_batch_step']:.2f} ms" for k in ROWS)
              + " | shares " + ", ".join(f"{k} {v:.0%}" for k, v in row["share"].items()))
        out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
