"""Speed of the skin distances: closed forms against golden-section search → `benchmarks/geometry/result.json`.

Times `segment_box_distance` and `segment_segment_distance` (closed forms) and the same
distances by `hrljax.envs.geometry.segment_min` (golden section over a convex point
distance) on `[batch, 9]` random segments — the Panda's 9 capsules per env — sharded over the
host devices as in `make bench`, inside a jitted `lax.scan` of `--chunk` calls. Also
reports the largest difference between the two methods.

    python -m experiments.bench_geometry [--batch 1024]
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
    p.add_argument("--batch", type=int, default=1024)
    p.add_argument("--chunk", type=int, default=20)
    p.add_argument("--seconds", type=float, default=1.0, help="per timed round")
    p.add_argument("--rounds", type=int, default=5, help="interleaved rounds; the median is reported")
    p.add_argument("--devices", type=int, default=os.cpu_count() or 1)
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "geometry" / "result.json"))
    args = p.parse_args(argv)
    from hrljax.runtime import use_host_devices

    use_host_devices(args.devices)  # before JAX starts its backend

    import jax
    import jax.numpy as jnp
    import numpy as np
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    from hrljax.envs import geometry as G

    shard = NamedSharding(Mesh(np.array(jax.local_devices()), ("batch",)), PartitionSpec("batch"))
    B = args.batch
    k1, k2, k3 = jax.random.split(jax.random.PRNGKey(0), 3)
    a = jax.device_put(jax.random.normal(k1, (B, 9, 3)) * 0.5, shard)
    b = jax.device_put(a + jax.random.normal(k2, (B, 9, 3)) * 0.3, shard)
    c = jax.device_put(jax.random.normal(k3, (B, 1, 3)) * 0.5, shard)
    half, yaw = jnp.array([0.05, 0.05, 0.1]), jnp.zeros(())
    methods = {
        "segment_box/closed_form": lambda a, b, c: G.segment_box_distance(a, b, c, yaw, half),
        "segment_box/golden_section": lambda a, b, c: G.segment_min(lambda q: G.point_box_distance(q, c, yaw, half), a, b),
        "segment_segment/closed_form": lambda a, b, c: G.segment_segment_distance(a, b, c, c + 0.4),
        "segment_segment/golden_section": lambda a, b, c: G.segment_min(
            lambda q: G.point_segment_distance(q, c, c + 0.4), a, b),
    }

    def scanned(fn):
        def run(a, b, c):
            def body(x, _):  # shift the segments a little each call, so no call is hoisted
                return x + 1e-3, jnp.min(fn(a + x[:, None, None], b, c), -1)
            return jax.lax.scan(body, jnp.zeros(B), None, length=args.chunk)[1]
        return jax.jit(run)

    programs = {k: scanned(f) for k, f in methods.items()}
    values = {k: np.asarray(jax.jit(f)(a, b, c)) for k, f in methods.items()}
    for f in programs.values():
        jax.block_until_ready(f(a, b, c))
    times = {k: [] for k in programs}
    for _ in range(args.rounds):
        for k, f in programs.items():
            n, t0 = 0, time.perf_counter()
            while time.perf_counter() - t0 < args.seconds or n < 3:
                jax.block_until_ready(f(a, b, c))
                n += 1
            times[k].append(1e3 * (time.perf_counter() - t0) / (n * args.chunk))
    rows = {k: {"ms_per_call": float(np.median(v)), "ms_min": float(np.min(v))} for k, v in times.items()}
    out = {"batch": B, "segments_per_env": 9, "devices": len(jax.local_devices()), "methods": rows, "speedup": {},
           "max_abs_difference_m": {}}
    for shape in ("segment_box", "segment_segment"):
        closed, golden = f"{shape}/closed_form", f"{shape}/golden_section"
        out["speedup"][shape] = rows[golden]["ms_per_call"] / rows[closed]["ms_per_call"]
        out["max_abs_difference_m"][shape] = float(np.abs(values[closed] - values[golden]).max())
        print(f"{shape}: closed form {rows[closed]['ms_per_call']:.3f} ms, golden section "
              f"{rows[golden]['ms_per_call']:.3f} ms per [{B}, 9] call: {out['speedup'][shape]:.1f}x; "
              f"max |difference| {out['max_abs_difference_m'][shape]:.1e} m")
    path = pathlib.Path(args.out)
    path.write_text(json.dumps(with_provenance("experiments.bench_geometry", out), indent=2) + "\n")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
