"""The names of the `vmap` axes hrljax batches over, and a vote across whichever are bound.

Two batch axes nest in a training run: the trainers' seeds (`jax.vmap(trainer.chunk,
axis_name=SEED_AXIS)` in `hrljax.runner`) around the parallel envs
(`VmapWrapper`, `ENV_AXIS`). Under `vmap` a `lax.cond` whose
predicate is batched becomes a select that computes *both* branches for every member, so a
branch meant to run rarely (an episode reset, a PPO update once the rollout is full) would run
every step. `any_over` turns such a predicate into one shared by the whole batch.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp

ENV_AXIS = "envs"
"""`vmap` axis name of the parallel envs (`VmapWrapper`)."""
SEED_AXIS = "seeds"
"""`vmap` axis name of the independent seeds of one training program (`hrljax.runner`)."""


def any_over(pred: jax.Array, axes: Sequence[str | None] = (ENV_AXIS, SEED_AXIS)) -> jax.Array:
    """`pred` (bool or 0/1, any shape) OR-ed over every named `vmap` axis in `axes` that is
    bound where this is traced; an unbound name (or None) is skipped, so one function runs the
    same inside and outside those vmaps.

    The result is unbatched along the reduced axes: `lax.cond` on it stays a real branch
    there. Callers must make the branch correct for members whose own `pred` is false (for
    example by picking per member inside it, as `AutoReset` does),
    or use it only where `pred` is the same for every member (a schedule).

    Returns:
      bool, the shape of `pred` minus the reduced (implicit) batch axes.
    """
    x = jnp.asarray(pred).astype(jnp.int32)
    for name in axes:
        if name is None:
            continue
        try:
            x = jax.lax.pmax(x, name)
        except NameError:  # "unbound axis name": not under that vmap here
            pass
    return x > 0


def seed_schedule(pred: jax.Array) -> jax.Array:
    """`pred` for a `lax.cond` whose condition is a schedule every seed follows alike
    (`steps >= learning_starts`, `updates % policy_delay == 0`, a full rollout): OR-ed over
    `SEED_AXIS` when that axis is bound, so the seed `vmap` keeps the branch instead of
    computing both sides every step. Not for per-seed conditions (a seed's own freeze)."""
    return any_over(pred, (SEED_AXIS,))


def batched_once(branch):
    """`branch` (a `lax.cond` branch function) as one `jax.jit` call, so that each `vmap`
    around the cond batches its body once instead of twice.

    Why: with an unbatched predicate (the point of `any_over`), JAX's cond batching rule
    (`jax/_src/lax/control_flow/conditionals.py`, jax 0.6.2) batches every branch twice: once to
    learn which outputs come out batched, then again with those outputs instantiated. Each pass
    goes through the whole branch, and under the two named axes a training run has, the work
    repeats at each. A `jax.jit` call inside the branch is batched once per `vmap` and the
    second pass reuses that result (the pjit batching rule caches it by which inputs are batched).
    For an orchard DDPG chunk, whose auto-reset branch holds the env's whole reset (about 6,000
    jaxpr equations), tracing fell from 34–35 s to 29–30 s (on a slow day); the compiled program
    computes the same floats bit for bit (`python -m experiments.trace_reuse`, `batched_once` rows of
    `benchmarks/trace_reuse/result.json`). Worth it only for a large branch.
    """
    return jax.jit(branch)
