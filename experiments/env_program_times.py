"""Where a test's time goes on an MJX env: tracing, compiling, running → `benchmarks/env_program_times/result.json`.

`python -m experiments.env_program_times [--envs orchard panda_avoid point_maze]`

Each env runs in a fresh process with the persistent compilation cache off, so every compile is
cold, as in a clean-clone `make test`. Two programs per env, the two kinds the registry
contract compiles (`tests/envs/test_registry_loop.py`, `test_registry_siblings.py`):

* `batched`: the wrapped (time limit, auto-reset, vmap) `reset` and `step` at B = 4, what
  `make train` runs; timed as trace + lower, then XLA compile, per program, and the step's
  steady time per call.
* `unbatched_rollout`: the bare env's `reset` and a 12-step `lax.scan` of `step` in one
  program, built by the siblings' test itself (`_sibling_rollout`).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import subprocess
import sys

from experiments.report import with_provenance

ROOT = pathlib.Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time
import hrljax, jax, jax.numpy as jnp
from hrljax.envs import wrap

name, B = sys.argv[1], 4
env = hrljax.make(name)
out = {"env": name, "batch": B}

def timed(fn, *args):
    t0 = time.perf_counter(); lowered = jax.jit(fn).lower(*args); t1 = time.perf_counter()
    compiled = lowered.compile(); t2 = time.perf_counter()
    return compiled, {"trace_lower_s": round(t1 - t0, 2), "compile_s": round(t2 - t1, 2)}

batched = wrap(env, batch_size=B)
keys = jax.random.split(jax.random.PRNGKey(0), B)
reset, out["batched_reset"] = timed(lambda k, p: batched.reset(k, p), keys, env.default_params())
state = reset(keys, env.default_params())
zeros = jnp.zeros((B, env.action_size))
step, out["batched_step"] = timed(batched.step, state, zeros)
state = jax.block_until_ready(step(state, zeros))
t0 = time.perf_counter()
for _ in range(50):
    state = step(state, zeros)
jax.block_until_ready(state)
out["batched_step"]["run_ms_per_call"] = round((time.perf_counter() - t0) / 50 * 1e3, 2)

from tests.envs import SIBLING_STEPS as STEPS
from tests.envs.test_registry_siblings import _sibling_rollout  # the very program the test compiles


_, rollout = _sibling_rollout(name)
_, out["unbatched_rollout"] = timed(rollout, jax.random.PRNGKey(0), jnp.zeros((STEPS, env.action_size)))
print("RESULT" + json.dumps(out))
"""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="+", default=["orchard", "panda_avoid", "point_maze"])
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "env_program_times" / "result.json"))
    args = parser.parse_args(argv)
    rows = []
    for name in args.envs:
        proc = subprocess.run([sys.executable, "-c", CHILD, name], capture_output=True, text=True, cwd=ROOT)
        if proc.returncode != 0:
            raise SystemExit(f"{name}: child failed\n{proc.stderr[-3000:]}")
        row = json.loads(next(x for x in proc.stdout.splitlines() if x.startswith("RESULT"))[len("RESULT"):])
        print(json.dumps(row), flush=True)
        rows.append(row)
    pathlib.Path(args.out).write_text(json.dumps(with_provenance("experiments.env_program_times", {"command": "python -m experiments.env_program_times "
                                                  + " ".join(["--envs", *args.envs]), "rows": rows}), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
