"""Can the orchard be harvested with far fewer collisions than a random policy at all? A scripted
evasion of walking humans over the pipeline's rule → ``benchmarks/orchard_evade.{json,md}``.

Issue 6 asks HDDPG to collide far less than a random policy. Most of HDDPG's collisions are walking
humans, who are blind to the robot and walk the lane it harvests; the frozen base-avoid worker W4
sees only the nearest obstacle's distance and direction (SPEC §5), not where a human is going, and a
rule that switches W4 on whenever a human closes in (``orchard_tradeoff``'s ``human rule``) does no
better than HDDPG. This asks what a controller that *does* use the humans' motion can reach: the
harvest rule over the same frozen workers (:func:`~hrljax.envs.orchard.harvest_rule`, the
pipeline's ``rule`` row), overridden while the nearest human is closing on the platform with less
than ``d`` [m] between them. Then the arm is stowed and the platform drives out of the human's
path by :func:`evasive_command`, a hand-written differential-drive law, not a learned worker.
It reads the full task's ``observe_humans`` variables (not SPEC §5's state; the same dynamics
and episodes), and it ignores trunks and crates while it evades.

Every row is evaluated as the pipeline evaluates its rows
(:func:`hrljax.pipelines.orchard.evaluate_policy`, its key, 5 seeds × 20 episodes); the JSON has
the pipeline's row format, so ``orchard_tradeoff --tables … benchmarks/orchard_evade.json`` draws
the rows beside the others.

    python -m experiments.orchard_evade --runs-dir RUNS [--clearances 0.5 1.0 1.4]

``RUNS`` holds the trained workers (``make train ENV=orchard ARGS="--runs-dir RUNS"``).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "orchard_evade.json"
TURN_GAIN = 2.0
"""Turn-rate command per radian of heading error (saturates at ±1, i.e. ±``base_turn``, beyond 0.5 rad)."""
HEAD_ON = 0.05
"""Below this miss distance [m] the human's line is taken as head-on and the platform leaves it to
the left of the human's motion."""


def evasive_command(rel, vel):
    """The platform's (forward speed, turn rate) commands in [−1, 1] that take it out of a human's path.

    The human's path relative to the platform passes closest at ``m = rel − (rel·v̂) v̂``; the
    platform heads for ``−m`` (away from the side the human will pass on; for a head-on approach,
    ``|m|`` < :data:`HEAD_ON`, to the left of the human's motion), forwards or backwards, whichever
    needs the smaller turn, at ``cos`` of the heading error, turning at :data:`TURN_GAIN` per radian.

    Args:
      rel: float32 [..., 2], the human's position minus the platform's [m], platform frame.
      vel: float32 [..., 2], the human's velocity minus the platform's [m/s], platform frame.

    Returns:
      float32 [..., 2], the full action's last two components (``a_6``, ``a_7``).
    """
    import jax.numpy as jnp

    vn = vel / (jnp.linalg.norm(vel, axis=-1, keepdims=True) + 1e-6)
    miss = rel - jnp.sum(rel * vn, axis=-1, keepdims=True) * vn
    miss_len = jnp.linalg.norm(miss, axis=-1, keepdims=True)
    left_of_motion = jnp.stack([-vn[..., 1], vn[..., 0]], -1)
    away = jnp.where(miss_len > HEAD_ON, -miss / jnp.maximum(miss_len, 1e-6), left_of_motion)
    phi = jnp.arctan2(away[..., 1], away[..., 0])                     # heading error, (−π, π]
    turn_error = jnp.where(jnp.abs(phi) <= jnp.pi / 2, phi, phi - jnp.pi * jnp.sign(phi))  # reversing
    return jnp.stack([jnp.cos(phi), jnp.clip(TURN_GAIN * turn_error, -1.0, 1.0)], -1)


def evade_policy(env, runs_dir: str, human_clearance: float, base_clearance: float = 0.3):
    """``policy(obs, key)`` for ``env`` (the full task with ``observe_humans``): the harvest rule over
    the frozen workers under ``runs_dir``, overridden by :func:`evasive_command` (arm idle, so
    stowed) while the nearest human closes with less than ``human_clearance`` [m] between them."""
    import jax.numpy as jnp

    from hrljax.envs.orchard import ARM_ACTIONS, harvest_rule
    from hrljax.envs.orchard.orchard import OBS_SIZE, nearest_human
    from hrljax.pipelines.orchard import rule_policy

    if not env.config.observe_humans:
        raise ValueError("evade_policy needs the full task with observe_humans=True")
    rule = rule_policy(env, runs_dir, lambda obs: harvest_rule(obs[..., :OBS_SIZE], base_clearance=base_clearance))

    def policy(obs, key):
        action = rule(obs, key)                                          # [..., 8]: arm, then base
        rel, vel, gap, closing = nearest_human(obs)
        evade = ((gap < human_clearance) & closing)[..., None]
        arm = jnp.where(evade, 0.0, action[..., : len(ARM_ACTIONS)])
        base = jnp.where(evade, evasive_command(rel, vel), action[..., len(ARM_ACTIONS):])
        return jnp.concatenate([arm, base], -1)

    return policy


def markdown(results: dict, meta: dict) -> str:
    """One line per row (mean ± std over seeds)."""
    lines = ["# Orchard: the harvest rule with a scripted evasion of walking humans "
             "(`python -m experiments.orchard_evade`)", "",
             f"{meta['seeds']} seeds × {meta['episodes']} episodes per row from the pipeline's evaluation key, "
             "on the full task with `observe_humans` (the same dynamics and episodes as `benchmarks/orchard.md`). "
             "`evade d`: `harvest_rule`, overridden by the scripted evasion while the nearest human closes with "
             "less than d metres between them. For comparison (`benchmarks/orchard.md`): random 0.02 apples and "
             "1.39 collisions, HDDPG 4.81 and 1.13, `rule` 4.51 and 2.22.", "",
             "| policy | apples | collisions | with humans | base travel m | steps/apple |",
             "|---|---|---|---|---|---|"]
    for name, r in results.items():
        cells = [f"{r[c]['mean']:.2f} ± {r[c]['std']:.2f}" for c in ("apples", "collisions")]
        cells += [f"{r[c]['mean']:.2f}" for c in ("human_collisions", "base_travel_m", "steps_per_apple")]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs-dir", default="runs", help="where the trained workers are")
    p.add_argument("--clearances", nargs="+", type=float, default=[0.5, 1.0, 1.4],
                   help="human clearances d [m] at which the evasion takes over (≤ 1.4: the observed "
                        "relative position is clipped at ±2 m per axis)")
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--out", default=str(OUT))
    args = p.parse_args(argv)
    if any(d < 0 for d in args.clearances):
        p.error(f"--clearances must be >= 0 m, got {args.clearances}")

    import jax
    from tqdm import tqdm

    import hrljax
    from hrljax.io.cache import enable_compilation_cache
    from hrljax.pipelines.orchard import EVAL_KEY, evaluate_policy

    enable_compilation_cache()
    env = hrljax.make("orchard", observe_humans=True)
    key = jax.random.PRNGKey(EVAL_KEY)
    results, t0 = {}, time.perf_counter()
    for d in tqdm(args.clearances, desc="evade", unit="row"):
        results[f"evade {d:g}"] = evaluate_policy(env, evade_policy(env, args.runs_dir, d), args.seeds,
                                                  args.episodes, key)
    meta = {"runs_dir": args.runs_dir, "seeds": args.seeds, "episodes": args.episodes,
            "clearances": args.clearances, "wall_s": time.perf_counter() - t0,
            "command": "python -m experiments.orchard_evade " + " ".join(sys.argv[1:] if argv is None else argv)}
    out = pathlib.Path(args.out)
    out.write_text(json.dumps({"meta": meta, "results": results}, indent=1) + "\n")
    out.with_suffix(".md").write_text(markdown(results, meta))
    print(markdown(results, meta))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
