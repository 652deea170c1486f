"""Could a leaner orchard MJCF bring MJX to 0.5× of the C library? → ``benchmarks/orchard_model_variants.json``

Issue 6 asks ``make bench`` for ≥ 0.5× on the orchard and gets about 0.3×. ``make profile`` says
half of a physics step is contacts and constraints, which MJX (no broad phase) evaluates for every
listed pair every step. This script asks what changing the model itself could give. It times the
bare physics, ``n`` × ``mjx.step`` under random velocity commands with the batch sharded over the
host devices, against the C library's ``mujoco.rollout`` on 2 threads with commands of the same
kind, for the committed model and variants derived from it with ``mujoco.MjSpec``
(:func:`variant_spec`):

* ``model``: ``envs_xml/orchard/orchard.xml``, as the env compiles it;
* ``no_visual``: every geom that meets nothing and carries no mass removed (canopies, heads,
  wheels, the platform's box, the apples) and the bodies so emptied (the five apples) detached:
  the same physics (``tests/test_orchard_model_variants.py`` checks the trajectories);
* ``culled``: ``no_visual`` with one trunk and one crate instead of six and two, both humans kept:
  the pairs a culling to the nearest obstacles would leave. Not the env's physics: a bound on what
  a broad phase of our own could give MJX;
* ``no_contacts``: the model with contacts off (joint limits still solved), the ceiling of any
  change to the contacts.

The obstacles stand where the XML puts them, metres from the robot, on both sides (the arm meets
the floor). The ratio is the median of ``--pairs`` paired rounds: MJX at the better batch of
``--batches``, then the better of two C rollouts (as in :mod:`experiments.bench_envs`).
``ratio_vs_model_c`` divides a variant's MJX rate by the C library's on the committed model, the
reference the issue's target is set against. Rates are physics steps per second.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
VARIANTS = ("model", "no_visual", "culled", "no_contacts")
"""The variants, in the order measured."""


def variant_spec(name: str):
    """The ``mujoco.MjSpec`` of the orchard variant ``name`` (one of :data:`VARIANTS`)."""
    import mujoco

    from hrljax.envs.orchard import build_xml

    if name not in VARIANTS:
        raise ValueError(f"variant {name!r}: expected one of {', '.join(VARIANTS)}")
    spec = mujoco.MjSpec.from_file(str(build_xml.XML_PATH))
    if name == "no_contacts":
        spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    if name in ("no_visual", "culled"):
        paired = {g for p in spec.pairs for g in (p.geomname1, p.geomname2)}
        for geom in [g for g in spec.geoms if g.name not in paired and (g.parent.mocap or g.mass == 0)]:
            geom.delete()
        for body in [b for b in spec.bodies if b.mocap and not b.geoms]:
            spec.detach_body(body)
    if name == "culled":
        keep = {"trunk0", "crate0"}
        gone = {f"trunk{i}" for i in range(build_xml.N_TREES)} | {f"crate{i}" for i in range(build_xml.N_CRATES)}
        for pair in [p for p in spec.pairs if p.geomname2 in gone - keep]:
            pair.delete()
        for body in [b for b in spec.bodies if {g.name for g in b.geoms} & (gone - keep)]:
            spec.detach_body(body)
    return spec


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--variants", nargs="*", default=list(VARIANTS), choices=VARIANTS)
    p.add_argument("--batches", nargs="*", type=int, default=[256, 1024])
    p.add_argument("--chunk", type=int, default=20, help="physics steps per jitted call")
    p.add_argument("--seconds", type=float, default=1.0, help="MJX seconds per timed round")
    p.add_argument("--c-batch", type=int, default=256, help="C rollouts per call")
    p.add_argument("--c-steps", type=int, default=1000, help="physics steps per C rollout")
    p.add_argument("--pairs", type=int, default=5, help="paired MJX/C rounds (median)")
    p.add_argument("--devices", type=int, default=os.cpu_count() or 1)
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "orchard_model_variants.json"))
    args = p.parse_args(argv)
    from hrljax.runtime import use_host_devices

    use_host_devices(args.devices)  # before JAX starts its backend

    import jax
    import mujoco
    import numpy as np
    from mujoco import mjx, rollout
    from tqdm import tqdm

    from experiments import batch_shardings, paired_rounds
    from hrljax.io.cache import enable_compilation_cache

    enable_compilation_cache()
    shard, whole = batch_shardings()
    cmd = 1.0  # velocity commands in [-1, 1] (m/s, rad/s): the platform drives, the arm meets the floor
    rng = np.random.default_rng(0)

    def mjx_rate(m, B):
        """A function timing one round of MJX physics steps/s at batch ``B``."""
        mx = mjx.put_model(m)
        data = jax.device_put(jax.vmap(lambda _: mjx.make_data(mx))(np.arange(B)), shard)

        def chunk(d, key):
            def body(d, k):
                u = jax.random.uniform(k, (B, m.nu), minval=-cmd, maxval=cmd)
                return jax.vmap(lambda di, ui: mjx.step(mx, di.replace(ctrl=ui)))(d, u), None
            return jax.lax.scan(body, d, jax.random.split(key, args.chunk))[0]

        step = jax.jit(chunk, in_shardings=(shard, whole), out_shardings=shard, donate_argnums=0)
        held = {"d": step(data, jax.random.PRNGKey(0)), "k": jax.random.PRNGKey(1)}
        jax.block_until_ready(held["d"])

        def rate() -> float:
            calls, t0 = 0, time.perf_counter()
            while time.perf_counter() - t0 < args.seconds or calls < 3:
                held["k"], sub = jax.random.split(held["k"])
                held["d"] = step(held["d"], sub)
                jax.block_until_ready(held["d"].qpos)
                calls += 1
            return calls * args.chunk * B / (time.perf_counter() - t0)

        return rate

    def c_rate(m):
        """A function timing one C rollout on 2 threads, physics steps/s."""
        nb, T = args.c_batch, args.c_steps
        d = mujoco.MjData(m)
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        start = np.zeros(mujoco.mj_stateSize(m, spec))
        mujoco.mj_getState(m, d, start, spec)
        start = np.tile(start, (nb, 1))
        ctrl = rng.uniform(-cmd, cmd, (nb, T, m.nu))
        runner, datas = rollout.Rollout(nthread=2), [mujoco.MjData(m) for _ in range(2)]

        def rate() -> float:
            t0 = time.perf_counter()
            runner.rollout([m] * nb, datas, start, ctrl)
            return nb * T / (time.perf_counter() - t0)

        rate()  # warm-up
        return rate, runner

    results = {"settings": {k: getattr(args, k) for k in ("batches", "chunk", "seconds", "c_batch", "c_steps",
                                                         "pairs", "devices")}, "variants": {}}
    bar = tqdm(args.variants, desc="variants", unit="model")
    for name in bar:
        bar.set_postfix_str(name)
        m = variant_spec(name).compile()
        mjx_rates = {B: mjx_rate(m, B) for B in args.batches}
        first = {B: r() for B, r in mjx_rates.items()}
        best = max(first, key=first.get)
        c_once, runner = c_rate(m)
        pairs = paired_rounds(mjx_rates[best], c_once, args.pairs)
        runner.close()
        ratios = [a / c for a, c in pairs]
        results["variants"][name] = {
            "model": {"nbody": m.nbody, "ngeom": m.ngeom, "nmocap": m.nmocap, "npair": m.npair},
            "mjx_physics_steps_per_s": {str(B): v for B, v in first.items()}, "best_batch": best,
            "paired": {"mjx": [a for a, _ in pairs], "c_2thread": [c for _, c in pairs], "ratios": ratios},
            "mjx_median": float(np.median([a for a, _ in pairs])), "c_median": float(np.median([c for _, c in pairs])),
            "ratio": float(np.median(ratios))}
    base = results["variants"].get("model")
    for row in results["variants"].values():  # against the committed model: what a change would buy
        if base:
            row["mjx_speedup_vs_model"] = row["mjx_median"] / base["mjx_median"]
            row["ratio_vs_model_c"] = row["mjx_median"] / base["c_median"]
    print(f"{'variant':<12}{'bodies':>7}{'pairs':>6}{'MJX /s':>11}{'C 2thr /s':>11}{'MJX/C':>7}"
          f"{'MJX/C(model)':>14}{'MJX vs model':>14}")
    for name, row in results["variants"].items():
        vs = (f"{row['ratio_vs_model_c']:>14.2f}{row['mjx_speedup_vs_model']:>13.2f}x" if base else f"{'-':>14}{'-':>14}")
        print(f"{name:<12}{row['model']['nbody']:>7}{row['model']['npair']:>6}{row['mjx_median']:>11,.0f}"
              f"{row['c_median']:>11,.0f}{row['ratio']:>7.2f}{vs}")
    out = pathlib.Path(args.out)
    out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
