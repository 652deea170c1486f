"""Is XLA:CPU's runtime what holds MJX back? The orchard bench under both of jaxlib 0.6.2's CPU
runtimes. → `benchmarks/xla_cpu_runtime/result.json`.

jaxlib 0.6.2 (the pin, `docs/performance.md`) runs compiled CPU programs on its "thunk" runtime by default and
still accepts `--xla_cpu_use_thunk_runtime=false` for the older one that newer JAX removed. This
runs `experiments.bench_envs` (`make bench`) once under each, in its own process (XLA reads
its flags once, at start), one XLA host device each: the old runtime cannot run programs sharded
over several devices (it aborts with "Legacy XLA:CPU runtime does not support collective
execution"). Each process measures MJX and the C library back to back (`--pairs`), so the two
quotients are comparable even if the machine's speed drifts between them.

    python -m experiments.xla_cpu_runtime [--env orchard] [--batch 1024] [--pairs 3]
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

from experiments.report import with_provenance

ROOT = pathlib.Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "xla_cpu_runtime" / "result.json"
RUNTIMES = {"thunk (default)": "", "legacy": "--xla_cpu_use_thunk_runtime=false"}
"""Each measured runtime and the `XLA_FLAGS` entry that selects it."""


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="orchard")
    p.add_argument("--batch", type=int, default=1024)
    p.add_argument("--pairs", type=int, default=3)
    p.add_argument("--out", default=str(OUT))
    args = p.parse_args(argv)
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, flag in RUNTIMES.items():
            out = pathlib.Path(tmp) / "bench.json"
            env = dict(os.environ, XLA_FLAGS=" ".join(f for f in (os.environ.get("XLA_FLAGS", ""), flag) if f))
            t0 = time.time()
            subprocess.run([sys.executable, "-m", "experiments.bench_envs", "--envs", args.env, "--batches",
                            str(args.batch), "--devices", "1", "--pairs", str(args.pairs), "--out", str(out)],
                           check=True, cwd=ROOT, env=env)
            r = json.loads(out.read_text())["envs"][args.env]
            rows[name] = {"xla_flag": flag, "mjx_steps_per_s": r["mjx_best_steps_per_s"],
                          "compile_s": r["max_compile_s"], "c_2thread_steps_per_s": r["c_2thread_steps_per_s"],
                          "ratio_vs_c_2thread": r["ratio_vs_c_2thread"], "wall_s": time.time() - t0}
            print(f"{name}: MJX {r['mjx_best_steps_per_s']:,.0f} env steps/s at B={args.batch} on 1 device, "
                  f"compile {r['max_compile_s']:.1f} s, {r['ratio_vs_c_2thread']:.3f}x the C library on 2 threads")
    meta = {"env": args.env, "batch": args.batch, "devices": 1, "pairs": args.pairs,
            "command": "python -m experiments.xla_cpu_runtime " + " ".join(sys.argv[1:] if argv is None else argv)}
    pathlib.Path(args.out).write_text(json.dumps(with_provenance("experiments.xla_cpu_runtime", {"meta": meta, "runtimes": rows}), indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
