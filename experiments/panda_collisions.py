"""Where a trained monolithic Panda controller collides: its success and collision rates as the
Panda pipeline measures them, and the collisions split by cause and by scene.

``python -m experiments.panda_collisions RUN_DIR [--episodes 100] [--out JSON]``

``RUN_DIR`` is a DDPG run on ``panda_reach_avoid`` (``make train ENV=panda_reach_avoid ALGO=ddpg``,
any number of vmapped seeds). The evaluation env is the pipeline's
(:func:`hrljax.envs.panda.evaluation_env`: seed 002's random scenes, so a run trained on more
blocked or beside scenes is measured on those; episodes end with their success, as in the seed's
test). ``--tau-o`` counts collisions at another τ_o than the run's. ``--whole-episodes`` runs
every episode to the time limit instead, counting collisions after success too (the protocol of
the figures before session 12). Two evaluations, both greedy, ``--episodes`` random episodes per
seed, τ_o of the run's env (or ``--tau-o``'s):

* the pipeline's own (:func:`hrljax.pipelines.panda.evaluate`, key 2021): success, collision,
  table-dip rates and the average minimum distance — the numbers of ``benchmarks/panda.md``;
* a breakdown over the same number of episodes (key 2022): a collision with the obstacle or only
  a capsule dipping below the table top, and whether the obstacle stood *in the way* at the
  start (its centre within :data:`IN_THE_WAY` of the horizontal line from the robot's base to the
  target): the collision rate inside and outside such scenes; and, at the first colliding step
  of each obstacle collision, whether the end-effector was already at the target (within τ_s),
  which capsule was nearest the box, and, for those at the target, whether turning joint 7 alone
  (:data:`WRIST_ANGLES` angles over its range; the TCP lies on its axis and stays put) would have
  kept ``d_min`` at τ_o or more.

Prints a table and writes ``--out`` (JSON) when given.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
from collections import Counter

import jax
import jax.numpy as jnp
import numpy as np

IN_THE_WAY = 0.15
"""Obstacle centre to the base→target line (horizontal) [m] below which the obstacle is in the way."""
WRIST_ANGLES = 64
"""Joint-7 angles tried, evenly over its range, when asking whether turning the wrist clears a collision."""


def breakdown(ctrl, episodes: int, key: jax.Array) -> dict:
    """Per-episode collision causes and scene class over ``episodes`` greedy episodes per seed."""
    from mujoco import mjx

    from hrljax.envs.geometry import point_segment_distance, segment_box_distance
    from hrljax.envs.panda.build_xml import CAPSULES, JOINT_LIMITS, OBSTACLE_HALF
    from hrljax.envs.wrappers import TimeLimit, VmapWrapper

    env, act = ctrl.env, ctrl.loaded["monolithic"].trainer.act
    params = ctrl.params["monolithic"]
    seeds = int(jax.tree.leaves(params)[0].shape[0])
    stack = VmapWrapper(TimeLimit(env), episodes)

    half = jnp.asarray(OBSTACLE_HALF)

    def nearest_capsule(data, obstacle):
        a, b = env.capsules(data)
        return jnp.argmin(segment_box_distance(a, b, obstacle, jnp.zeros(()), half) - env._cap_r)

    def per_seed(p, k):
        start = stack.reset(k, None)

        def body(carry, _):
            s, alive = carry  # alive: the episode has not ended (success ends it under the test protocol)
            s = stack.step(s, act(p, s.obs))
            capsule = jax.vmap(nearest_capsule)(s.data, s.info["obstacle"])
            out = (alive * s.metrics["colliding"], alive * s.metrics["table"], s.metrics["d_target"], capsule,
                   s.data.qpos, s.info["obstacle"])
            return (s, alive * (1.0 - s.done)), out

        _, per_step = jax.lax.scan(body, (start, jnp.ones(episodes)), None, env.episode_length)
        return (start.info["target"], start.info["obstacle"]) + per_step

    target, obstacle, colliding, table, d_target, capsule, qpos, box = (
        np.asarray(x) for x in jax.jit(jax.vmap(per_seed))(params, jax.random.split(key, seeds)))
    any_hit = colliding.max(1) > 0  # [seeds, episodes]; the per-step arrays are [seeds, steps, episodes]
    table_hit = table.max(1) > 0
    obstacle_step = (colliding - table) > 0  # a colliding step that is not (only) a table dip
    obstacle_hit = obstacle_step.max(1)
    first = obstacle_step.argmax(1)[:, None, :]  # the first such step
    at_first = lambda x: np.take_along_axis(  # noqa: E731
        x, first.reshape(first.shape + (1,) * (x.ndim - 3)), axis=1)[:, 0][obstacle_hit]
    at_target = at_first(d_target) < env.config.tau_s
    wrist = jnp.linspace(*JOINT_LIMITS[6], WRIST_ANGLES)

    def best_wrist(q, o):  # the largest d_min over joint-7 angles, the other joints held
        d = jax.vmap(lambda a: env.d_min(mjx.kinematics(env.mjx_model, env.make_data(q.at[6].set(a))), o))(wrist)
        return d.max()

    cases = (jnp.asarray(at_first(qpos)[at_target]), jnp.asarray(at_first(box)[at_target]))
    cleared = np.asarray(jax.jit(jax.vmap(best_wrist))(*cases)) >= env.config.tau_o if len(cases[0]) else np.zeros(0)
    names = [body for body, *_ in CAPSULES]
    by_capsule = Counter(f"{i}:{names[i]}" for i in at_first(capsule))
    way = np.asarray(point_segment_distance(obstacle[..., :2], np.zeros_like(target[..., :2]), target[..., :2])) < IN_THE_WAY
    rate = lambda x: float(np.mean(x)) if np.size(x) else None  # noqa: E731  (None: no such episode; strict JSON)
    return {"episodes": int(any_hit.size), "collision": rate(any_hit), "obstacle_collision": rate(obstacle_hit),
            "table_dip": rate(table_hit), "in_the_way_share": rate(way),
            "obstacle_collision_in_the_way": rate(obstacle_hit[way]),
            "obstacle_collision_otherwise": rate(obstacle_hit[~way]),
            "obstacle_collisions_in_the_way_share": float(obstacle_hit[way].sum() / max(obstacle_hit.sum(), 1)),
            "obstacle_collisions_at_target_share": rate(at_target),
            "at_target_cleared_by_joint7_share": rate(cleared),
            "obstacle_collisions_by_capsule": dict(sorted(by_capsule.items()))}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run_dir")
    p.add_argument("--episodes", type=int, default=100, help="random episodes per seed")
    p.add_argument("--out", default=None, help="JSON path")
    p.add_argument("--whole-episodes", action="store_true",
                   help="run every episode to the time limit (count collisions after success too)")
    p.add_argument("--tau-o", type=float, default=None,
                   help="count collisions at this τ_o [m] instead of the run's (a run trained at the seed's "
                        "100 mm, tested at 50 mm)")
    args = p.parse_args(argv)
    if args.episodes < 1:
        raise SystemExit(f"--episodes {args.episodes}: expected >= 1")
    from hrljax.io.cache import enable_compilation_cache
    from hrljax.pipelines.panda import Controllers, _rates, _summary, evaluate

    enable_compilation_cache()
    ctrl = Controllers({"monolithic": args.run_dir})
    if ctrl.loaded["monolithic"].env_name != "panda_reach_avoid":
        raise SystemExit(f"{args.run_dir}: a {ctrl.loaded['monolithic'].env_name} run; expected panda_reach_avoid")
    env = ctrl.env
    if args.tau_o is not None:
        if not args.tau_o > 0:
            raise SystemExit(f"--tau-o {args.tau_o}: expected > 0 [m]")
        env = ctrl.env = type(env)(env.task, dataclasses.replace(env.config, tau_o=args.tau_o))
    if args.whole_episodes:
        ctrl.env = type(env)(env.task, dataclasses.replace(env.config, end_on_success=False))
    out, _ = evaluate(ctrl.env, ctrl.flat("monolithic"), ctrl.params["monolithic"], jax.random.PRNGKey(2021),
                      args.episodes)
    summary = _summary(_rates(out))
    split = breakdown(ctrl, args.episodes, jax.random.PRNGKey(2022))
    loaded = ctrl.loaded["monolithic"]
    res = {"run_dir": str(args.run_dir), "protocol": "whole episodes" if args.whole_episodes else "ends on success",
           "tau_o": ctrl.env.config.tau_o, "episodes_per_seed": args.episodes,
           "env_overrides": json.loads((pathlib.Path(args.run_dir) / "config.json").read_text())["run"].get(
               "env_overrides", []),
           "agent": {k: list(v) if isinstance(v, tuple) else v
                                                   for k, v in vars(loaded.config).items()},
           "evaluation": summary, "breakdown": split}
    for k in ("success", "collision", "table", "d_min_avg"):
        v = summary[k]
        unit = "m" if k == "d_min_avg" else "%"
        scale = 1.0 if unit == "m" else 100.0
        print(f"{k:10s} {scale * v['mean']:6.3g} ± {scale * v['std']:.3g} {unit}  per seed "
              f"{[round(scale * x, 3) for x in v['per_seed']]}")
    for k, v in split.items():
        print(f"{k:38s} {v:.3f}" if isinstance(v, float) else f"{k:38s} {v}")
    if args.out:
        pathlib.Path(args.out).write_text(json.dumps(res, indent=1) + "\n")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
