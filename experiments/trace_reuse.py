"""What tracing costs an orchard program: two ways to trace less that were measured and left out
because they change the orchard's floats, and two that keep them and were kept
→ `benchmarks/trace_reuse/result.json`.

`python -m experiments.trace_reuse [--rounds 2]`

Every case runs in a fresh process with `HRLJAX_FAST_COMPILE=1` (as `make test`) and an empty
compilation cache. Times are of `jax.make_jaxpr` (tracing only: no lowering, no compile).

* `layers` (`--env`, default `orchard_arm_reach`): the env's step one layer at a time: the
  bare env; `vmap` over 16 envs; the training stack (time limit, auto-reset, 16 envs,
  `hrljax.envs.wrap`); that stack under a 2-seed `vmap` named
  `SEED_AXIS`, as `hrljax.train` runs seeds. A fresh env each.
* `repeats` (the full `orchard`): `plain` as the code is; `jitted` with `MjxEnv.step`
  and `reset` wrapped in a `jax.jit` made once per env instance, so that JAX keeps their
  jaxprs (and their batched forms) and a second program over the same env does not trace the
  physics again. The seed-vmapped stack's step twice on one env, the same stack at 4 envs, then a
  DDPG chunk (the pipeline's worker settings, 2 seeds) twice over that env.
* `one_seed` (`--env`): the pipeline's DDPG chunk for one seed, traced under
  `jax.vmap(..., axis_name=SEED_AXIS)` as `hrljax.train` runs it, and without the vmap.
* `same_floats`: whether each change computes the same floats as the code does, bit for bit:
  a 2-seed × 8-env, 100-step rollout with auto-resets of `orchard`, `panda_avoid` and
  `point_push` with and without the per-instance jit; one 256-step DDPG chunk on
  `point_maze` (no updates yet: env steps and exploration only) with and without the seed vmap.
* `batched_once` (`--cases batched_once` runs only this part and keeps the rest of `--out`):
  the saving that was kept, `hrljax.batching.batched_once` around
  `AutoReset`'s reset branch. `off` puts the plain branch back.
  The pipeline's DDPG chunk for `--env` under a 2-seed `vmap`, traced in both modes
  (`rounds` alternating pairs), and the rollout above in both modes for the same three envs,
  under `make test`'s fast compiles and under the default code generation. The other parts'
  `plain` mode is the code as it is, which includes this saving; their figures in the JSON
  were measured without it.
* `physics_once` (`--cases physics_once`): `hrljax.envs.mjx_env.kinematics`, one jitted
  call for every place an env computes MJX's kinematics (the Panda has four in a wrapped step:
  each substep, after the step, the reset and the auto-reset's carry-over; the orchard two).
  `physics_off` puts `mjx.kinematics` and `mjx.step` back. The seed-vmapped training stack's
  step (2 seeds × 16 envs) of `panda_avoid`, `orchard` and `point_push`, traced, lowered and
  compiled in both modes (`rounds` alternating pairs), and the rollout above in both modes.
  Jitting `step_on_kinematics` too was measured and left out: the
  Panda's trace fell a little further, but the orchard's rollout changed (1e-6 after one step).
* `jitted_now` (`--cases jitted_now`): `repeats` and the orchard's `same_floats` of the
  per-instance jit once more, on the code as it is (with `batched_once` and
  `physics_once`), to learn what that jit would still save the whole-pipeline test.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile

from experiments.report import with_provenance

ROOT = pathlib.Path(__file__).resolve().parents[1]

COMMON = r"""
import json, sys, time
import hrljax, jax, jax.numpy as jnp
from hrljax.batching import SEED_AXIS
from hrljax.envs import wrap
from hrljax.envs.mjx_env import MjxEnv


key = jax.random.PRNGKey(0)

def traced(fn, *args):
    t0 = time.perf_counter(); jax.make_jaxpr(fn)(*args); return round(time.perf_counter() - t0, 2)

def use_jitted_env():
    # MjxEnv.step and reset each through a jax.jit made once per env instance
    def jitted(name):
        original = getattr(MjxEnv, name)
        def method(self, *args):
            cache = self.__dict__.setdefault("_jitted", {})
            if name not in cache:
                cache[name] = jax.jit(lambda *a: original(self, *a))
            return cache[name](*args)
        return method
    step, reset = jitted("step"), jitted("reset")
    MjxEnv.step = step
    MjxEnv.reset = lambda self, key, params=None: reset(self, key, params)

def batched_once_mode(mode):
    # "off": AutoReset's reset branch as a plain function again (how it was before batched_once)
    if mode == "off":
        import hrljax.envs.wrappers as wrappers
        wrappers.batched_once = lambda branch: branch

def physics_once_mode(mode):
    # "physics_off": the env physics as plain functions again (without the shared kinematics)
    if mode == "physics_off":
        from mujoco import mjx
        import hrljax.envs.mjx_env as mjx_env
        import hrljax.envs.orchard.base as orchard_env
        import hrljax.envs.panda.base as panda_env
        for module in (mjx_env, orchard_env, panda_env):
            module.kinematics = mjx.kinematics
        mjx_env.mjx_step = mjx.step

def seed_stack(env, B=16, S=2):
    stack = wrap(env, batch_size=B)
    states = jax.eval_shape(jax.vmap(stack.reset), jax.random.split(key, S))
    return jax.vmap(stack.step, axis_name=SEED_AXIS), states, jnp.zeros((S, B, env.action_size))
"""

LAYERS = COMMON + r"""
name, B = sys.argv[1], 16
bare = hrljax.make(name)
state = jax.eval_shape(bare.reset, key)
batch = jax.eval_shape(jax.vmap(bare.reset), jax.random.split(key, B))
out = {"bare_step_s": traced(hrljax.make(name).step, state, jnp.zeros(bare.action_size)),
       "vmap16_step_s": traced(jax.vmap(hrljax.make(name).step), batch, jnp.zeros((B, bare.action_size)))}
stack = wrap(hrljax.make(name), batch_size=B)
out["wrapped16_step_s"] = traced(stack.step, jax.eval_shape(stack.reset, key), jnp.zeros((B, bare.action_size)))
out["seed_vmap2_wrapped16_step_s"] = traced(*seed_stack(hrljax.make(name)))
print("RESULT" + json.dumps(out))
"""

REPEATS = COMMON + r"""
mode = sys.argv[1]
if mode == "jitted":
    use_jitted_env()
from hrljax.agents.ddpg import DDPGConfig, make_train
env = hrljax.make("orchard")
out = {"mode": mode}
for i in range(2):
    out[f"seed_vmapped_stack_step_{i}_s"] = traced(*seed_stack(env))
stack = wrap(env, batch_size=4)
out["stack4_step_s"] = traced(stack.step, jax.eval_shape(stack.reset, key), jnp.zeros((4, env.action_size)))
cfg = DDPGConfig(num_envs=16, total_steps=512, chunk_steps=256, learning_starts=128, batch_size=128,
                 actor_hidden=(128, 128), critic_hidden=(128, 128), buffer_size=2_000, updates_per_step=4)
for i in range(2):
    trainer = make_train(cfg, env)
    states = jax.eval_shape(jax.vmap(trainer.init), jax.random.split(key, 2))
    out[f"ddpg_chunk_{i}_s"] = traced(jax.vmap(trainer.chunk, axis_name=SEED_AXIS), states)
print("RESULT" + json.dumps(out))
"""

ONE_SEED = COMMON + r"""
from hrljax.pipelines import orchard
name, mode = sys.argv[1], sys.argv[2]
cfg = orchard.PipelineConfig(worker_steps=512)
agent_config = next(s.agent for s in orchard.stages(cfg) if s.env == name)
from hrljax.agents.ddpg import make_train
trainer = make_train(agent_config, hrljax.make(name))
if mode == "seed_vmap":
    states = jax.eval_shape(jax.vmap(trainer.init), jax.random.split(key, 1))
    seconds = traced(jax.vmap(trainer.chunk, axis_name=SEED_AXIS), states)
else:
    seconds = traced(trainer.chunk, jax.eval_shape(trainer.init, key))
print("RESULT" + json.dumps({"mode": mode, "chunk_trace_s": seconds}))
"""

BATCHED_ONCE = COMMON + r"""
from hrljax.pipelines import orchard
name, mode = sys.argv[1], sys.argv[2]
batched_once_mode(mode)
cfg = orchard.PipelineConfig(worker_steps=512)
agent_config = next(s.agent for s in orchard.stages(cfg) if s.env == name)
from hrljax.agents.ddpg import make_train
trainer = make_train(agent_config, hrljax.make(name))
states = jax.eval_shape(jax.vmap(trainer.init), jax.random.split(key, 2))
print("RESULT" + json.dumps({"mode": mode, "chunk_trace_s": traced(jax.vmap(trainer.chunk, axis_name=SEED_AXIS), states)}))
"""

PHYSICS_ONCE = COMMON + r"""
name, mode = sys.argv[1], sys.argv[2]
physics_once_mode(mode)
step, states, actions = seed_stack(hrljax.make(name))
t0 = time.perf_counter()
lowered = jax.jit(step).trace(states, actions)
t1 = time.perf_counter()
lowered.lower().compile()
t2 = time.perf_counter()
print("RESULT" + json.dumps({"mode": mode, "env": name, "trace_s": round(t1 - t0, 2),
                             "lower_and_compile_s": round(t2 - t1, 2)}))
"""

ROLLOUT = COMMON + r"""
import numpy as np
mode, name, path = sys.argv[1], sys.argv[2], sys.argv[3]
if mode == "jitted":
    use_jitted_env()
batched_once_mode(mode)
physics_once_mode(mode)
env = hrljax.make(name)
stack = wrap(env, batch_size=8, episode_length=40)
low, high = env.action_bounds.low, env.action_bounds.high
def roll(k):
    def body(s, k):
        s = stack.step(s, jax.random.uniform(k, (8, env.action_size), minval=low, maxval=high))
        return s, (s.obs, s.reward)
    return jax.lax.scan(body, stack.reset(k), jax.random.split(k, 100))
out = jax.jit(jax.vmap(roll, axis_name=SEED_AXIS))(jax.random.split(jax.random.PRNGKey(3), 2))
np.save(path, np.concatenate([np.asarray(x, np.float64).ravel() for x in jax.tree.leaves(out)
                              if np.asarray(x).dtype.kind == "f"]))
print("RESULT{}")
"""

CHUNK = COMMON + r"""
import numpy as np
from hrljax.agents.ddpg import DDPGConfig, make_train
mode, path = sys.argv[1], sys.argv[2]
cfg = DDPGConfig(num_envs=16, total_steps=4096, chunk_steps=256, learning_starts=100_000, batch_size=128,
                 actor_hidden=(128, 128), critic_hidden=(128, 128), buffer_size=20_000)
trainer = make_train(cfg, hrljax.make("point_maze"))
keys = jax.random.split(key, 1)
if mode == "seed_vmap":
    state, _ = jax.jit(jax.vmap(trainer.chunk, axis_name=SEED_AXIS))(jax.jit(jax.vmap(trainer.init))(keys))
else:
    state, _ = jax.jit(trainer.chunk)(jax.jit(trainer.init)(keys[0]))
leaves = [np.asarray(x) for x in jax.tree.leaves(state)]
np.save(path, np.concatenate([x.astype(np.float64).ravel() for x in leaves if x.dtype.kind == "f"]))
print("RESULT{}")
"""

def _child(code: str, *args: str, fast: bool = True) -> dict:
    """Runs `code` in a fresh Python with an empty compilation cache (`fast`: with
    `HRLJAX_FAST_COMPILE=1`, as `make test`); its RESULT line."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "HRLJAX_FAST_COMPILE": "1" if fast else "0", "HRLJAX_CACHE_DIR": cache,
               "PYTHONPATH": str(ROOT)}
        proc = subprocess.run([sys.executable, "-c", code, *args], env=env, capture_output=True, text=True)
    if proc.returncode:
        raise RuntimeError(f"child {args} failed:\n{proc.stderr[-3000:]}")
    line = next(x for x in proc.stdout.splitlines() if x.startswith("RESULT"))
    return json.loads(line.removeprefix("RESULT"))


def _same_floats(code: str, modes: tuple[str, str], *args: str, fast: bool = True) -> dict:
    """Runs `code` once per mode, each saving its floats; whether they are equal bit for bit."""
    import numpy as np

    with tempfile.TemporaryDirectory() as tmp:
        arrays = []
        for mode in modes:
            path = str(pathlib.Path(tmp) / f"{mode}.npy")
            _child(code, mode, *args, path, fast=fast)
            arrays.append(np.load(path))
    a, b = arrays
    diff = np.abs(a - b)
    return {"values": int(a.size), "bitwise_equal": bool(np.array_equal(a, b, equal_nan=True)),
            "max_abs_diff": float(np.nanmax(diff)) if diff.size else 0.0,
            "first_differing_value": int(np.argmax(diff > 0)) if np.any(diff > 0) else None}


def _rollouts_alike(off: str) -> dict:
    """`ROLLOUT` in mode `off` against `on` for the orchard, `panda_avoid` and
    `point_push`, under `make test`'s fast compiles and the default code generation."""
    out = {}
    for fast in (True, False):
        for name in ("orchard", "panda_avoid", "point_push"):
            label = f"{name}_{'fast_compile' if fast else 'default_compile'}"
            out[label] = _same_floats(ROLLOUT, (off, "on"), name, fast=fast)
            print(label, out[label], flush=True)
    return out


def _batched_once(args) -> dict:
    """The `batched_once` part (module docstring)."""
    part = {"command": "python -m experiments.trace_reuse --cases batched_once --env "
                       f"{args.env} --rounds {args.rounds}", "env": args.env, "chunk_trace": []}
    for r in range(args.rounds):
        for mode in ("off", "on"):
            part["chunk_trace"].append({"round": r, **_child(BATCHED_ONCE, args.env, mode)})
            print(part["chunk_trace"][-1], flush=True)
    part["same_floats"] = _rollouts_alike("off")
    return part


def _physics_once(args) -> dict:
    """The `physics_once` part (module docstring)."""
    part = {"command": f"python -m experiments.trace_reuse --cases physics_once --rounds {args.rounds}",
            "seed_vmapped_stack_step": []}
    for r in range(args.rounds):
        for name in ("panda_avoid", "orchard", "point_push"):
            for mode in ("physics_off", "on"):
                part["seed_vmapped_stack_step"].append({"round": r, **_child(PHYSICS_ONCE, name, mode)})
                print(part["seed_vmapped_stack_step"][-1], flush=True)
    part["same_floats"] = _rollouts_alike("physics_off")
    return part


def _repeats(r: int) -> list[dict]:
    """Round `r` of `repeats`: `REPEATS` plain, then with the per-instance jit."""
    rows = []
    for mode in ("plain", "jitted"):
        rows.append({"round": r, **_child(REPEATS, mode)})
        print(rows[-1], flush=True)
    return rows


def _jitted_now(args) -> dict:
    """The `jitted_now` part (module docstring): `repeats` and the orchard's `same_floats`
    of the per-instance jit again, on the code as it is now."""
    part = {"command": f"python -m experiments.trace_reuse --cases jitted_now --rounds {args.rounds}",
            "repeats": [row for r in range(args.rounds) for row in _repeats(r)]}
    part["same_floats"] = {"jitted_env_orchard": _same_floats(ROLLOUT, ("plain", "jitted"), "orchard")}
    print(part["same_floats"], flush=True)
    return part


PARTS = {"batched_once": _batched_once, "physics_once": _physics_once}
"""The parts `--cases` can run alone (each merged into `--out`), which `all` runs too."""

REMEASURES = {"jitted_now": _jitted_now}
"""Parts `--cases` runs alone that measure again what `all` measures itself (not run by `all`)."""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="orchard_arm_reach", help="an orchard worker env (its pipeline stage)")
    parser.add_argument("--rounds", type=int, default=2, help="alternating pairs of each timing")
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "trace_reuse" / "result.json"))
    parser.add_argument("--cases", choices=("all", *PARTS, *REMEASURES), default="all",
                        help="batched_once, physics_once or jitted_now: only that part, merged into --out")
    args = parser.parse_args(argv)
    alone = {**PARTS, **REMEASURES}
    if args.cases in alone:
        path = pathlib.Path(args.out)
        out = json.loads(path.read_text()) if path.exists() else {}
        out[args.cases] = alone[args.cases](args)
        path.write_text(json.dumps(with_provenance("experiments.trace_reuse", out), indent=1) + "\n")
        print(f"wrote {args.out}")
        return 0
    out = {"command": "python -m experiments.trace_reuse " + " ".join(argv if argv is not None else sys.argv[1:]),
           "env": args.env, "cpus": os.cpu_count(), "layers": _child(LAYERS, args.env), "repeats": [],
           "one_seed": [], "same_floats": {}}
    print("layers [s]:", out["layers"], flush=True)
    for r in range(args.rounds):
        out["repeats"] += _repeats(r)
        for mode in ("seed_vmap", "no_vmap"):
            out["one_seed"].append({"round": r, **_child(ONE_SEED, args.env, mode)})
            print(out["one_seed"][-1], flush=True)
    for name in ("orchard", "panda_avoid", "point_push"):
        out["same_floats"][f"jitted_env_{name}"] = _same_floats(ROLLOUT, ("plain", "jitted"), name)
        print(name, out["same_floats"][f"jitted_env_{name}"], flush=True)
    out["same_floats"]["no_seed_vmap_point_maze_chunk"] = _same_floats(CHUNK, ("seed_vmap", "no_vmap"))
    print(out["same_floats"]["no_seed_vmap_point_maze_chunk"], flush=True)
    for name, part in PARTS.items():
        out[name] = part(args)
    pathlib.Path(args.out).write_text(json.dumps(with_provenance("experiments.trace_reuse", out), indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
