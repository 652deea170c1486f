"""Does the Panda need MuJoCo's joint-limit constraints? The env's command limit against them.

``python -m experiments.panda_joint_limits [--envs 256] [--steps 600] [--out JSON]``

The Panda model turns its limit constraints off (``FLAGS`` in :mod:`hrljax.envs.panda.build_xml`):
the env cuts each joint's command so that it stops at its range within one control step. This
script drives ``--envs`` envs for ``--steps`` control steps with bang-bang actions (each joint at
±1 or ±0.3 of its speed limit, redrawn every step, so joints keep running into their ranges), on
the model as committed and on the same model with the constraints turned back on, and reports
per variant:

* the largest excursion past a joint's range [rad] (per joint);
* the fastest joint speed as a multiple of its limit;
* the share of joint-steps within 1 mrad of a range end (how often the limits were in play).

Writes ``--out`` (JSON; default ``benchmarks/panda_joint_limits.json``).
"""

from __future__ import annotations

import argparse
import copy
import json
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", type=int, default=256)
    p.add_argument("--steps", type=int, default=600)
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "panda_joint_limits.json"))
    args = p.parse_args(argv)
    if args.envs < 1 or args.steps < 1:
        raise SystemExit(f"--envs {args.envs} --steps {args.steps}: expected >= 1 each")
    import jax
    import jax.numpy as jnp
    import mujoco
    import numpy as np
    from mujoco import mjx

    import hrljax
    from hrljax.envs import wrap
    from hrljax.io.cache import enable_compilation_cache

    enable_compilation_cache()
    B, T = args.envs, args.steps
    results = {"envs": B, "steps": T, "variants": {}}
    for label, constraints in (("committed (limit constraints off)", False), ("limit constraints on", True)):
        env = copy.copy(hrljax.make("panda_reach_avoid"))
        if constraints:
            m = copy.copy(env.mj_model)
            m.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
            env.mj_model, env.mjx_model = m, mjx.put_model(m)
            env._data_template = mjx.make_data(env.mjx_model)
        stack = wrap(env, batch_size=B, auto_reset=False, episode_length=T + 1)

        def body(s, k, stack=stack):
            k_sign, k_size = jax.random.split(k)
            size = jnp.where(jax.random.uniform(k_size, (B, 1)) < 0.5, 1.0, 0.3)
            s = stack.step(s, jnp.sign(jax.random.normal(k_sign, (B, 7))) * size)
            return s, (s.data.qpos, s.data.qvel)

        run = jax.jit(lambda s, key, body=body: jax.lax.scan(body, s, jax.random.split(key, T))[1])
        q, qd = (np.asarray(x) for x in run(stack.reset(jax.random.PRNGKey(0)), jax.random.PRNGKey(1)))
        lo, hi = env._q_lo, env._q_hi
        row = {"nefc": int(mjx.make_data(env.mjx_model)._impl.efc_J.shape[0]),  # MJX allocates a row per limit
               "max_excursion_rad": [float(x) for x in np.maximum(q - hi, lo - q).max(axis=(0, 1))],
               "max_speed_over_limit": float((np.abs(qd) / env._vmax).max()),
               "share_at_a_range_end": float(((q > hi - 1e-3) | (q < lo + 1e-3)).mean())}
        results["variants"][label] = row
        print(f"{label:36s} constraint rows {row['nefc']}, largest excursion "
              f"{1e3 * max(row['max_excursion_rad']):.2f} mrad, fastest {row['max_speed_over_limit']:.3f}× the limit, "
              f"{100 * row['share_at_a_range_end']:.1f} % of joint-steps at a range end")
    out = pathlib.Path(args.out)
    out.write_text(json.dumps(results, indent=1) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
