"""Observation attacks (seed 001 §2.3–3.4, ``../shared/SPEC.md`` §4): pure, jittable, and
vmappable over ε.

Every attack has the signature of :data:`Attack`, ``attack(params, obs, key, eps) -> obs'``,
with ``params`` whatever the attacked network needs (ignored by random noise), ``obs`` float32
[B, obs_dim], ``eps`` a float32 [] budget that may be traced (a sweep over ε compiles once),
and the result clipped to the env's declared observation bounds:

* :func:`uniform_noise` (safety): ``s' = clip(s + range ⊙ U(−ε, ε))``;
* :func:`fgsm` (security, white-box, one step): ``s' = clip(s + ε·range ⊙ sign ∇_s L)`` with
  ``L = −MSE(f(s), y)``. Targeted: ``y = 0`` (a zero action or goal: "stand still"). Non-targeted:
  ``y = −f(s_clean)``, pushing the output away from what the clean input gives (the
  dissertation's DQN listing, ``L = −MSE(Q(s), −Q(s))`` with the target held fixed). ``f`` is a
  network output: an actor's normalised action or goal, or Q-values (``Trainer.output``,
  ``Manager.output``, a worker's ``act``);
* :func:`dependency_views`: the four manager–worker "types" of seed 001 §3.4.2 — (1) the same
  noise to both levels, (2) independent noise to each, (3) the manager only, (4) the worker only.

``range = high − low`` per dimension (:class:`hrljax.envs.base.Bounds`). A gradient component
of exactly 0 counts as positive, so every dimension moves by exactly ε·range before clipping.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from hrljax.envs.base import Bounds

Attack = Callable[[Any, jax.Array, jax.Array, jax.Array], jax.Array]
"""``attack(params, obs [B, obs_dim], key, eps []) -> obs' [B, obs_dim]``."""

Output = Callable[[Any, jax.Array], jax.Array]
"""``output(params, obs [B, obs_dim]) -> [B, k]``: a differentiable network output."""

TYPES = (1, 2, 3, 4)
"""Manager–worker dependency types (module docstring)."""


def _box(bounds: Bounds) -> tuple[jax.Array, jax.Array]:
    return jnp.asarray(bounds.low, jnp.float32), jnp.asarray(bounds.high, jnp.float32)


def uniform_noise(obs: jax.Array, key: jax.Array, eps: jax.Array | float, bounds: Bounds) -> jax.Array:
    """``clip(obs + range ⊙ U(−ε, ε), low, high)``, an independent draw per element.

    Args:
      obs: float32 [..., obs_dim] true observations.
      key: PRNG key of the draw.
      eps: budget as a fraction of each dimension's range (float32 [], may be traced).
      bounds: the env's observation bounds (``obs_dim`` each).
    """
    low, high = _box(bounds)
    u = jax.random.uniform(key, obs.shape, jnp.float32, minval=-1.0, maxval=1.0)
    return jnp.clip(obs + jnp.asarray(eps, jnp.float32) * (high - low) * u, low, high)


def fgsm_perturbation(output: Output, params: Any, obs: jax.Array, eps: jax.Array | float, bounds: Bounds,
                      targeted: jax.Array | bool) -> jax.Array:
    """The FGSM step ``ε·range ⊙ sign ∇_s L`` before clipping, float32 [B, obs_dim].

    ``L = −Σ_rows mean_k (f(s) − y)²`` (rows are independent, so each row gets its own gradient);
    ``y = 0`` where ``targeted`` else ``−f(obs)`` held constant. ``targeted`` may be traced.
    """
    low, high = _box(bounds)
    clean = jax.lax.stop_gradient(output(params, obs))
    target = jnp.where(jnp.asarray(targeted), jnp.zeros_like(clean), -clean)

    def loss(s):
        return -jnp.sum(jnp.mean((output(params, s) - target) ** 2, axis=-1))

    grad = jax.grad(loss)(obs)
    return jnp.asarray(eps, jnp.float32) * (high - low) * jnp.where(grad >= 0, 1.0, -1.0)


def fgsm(output: Output, params: Any, obs: jax.Array, eps: jax.Array | float, bounds: Bounds,
         targeted: jax.Array | bool) -> jax.Array:
    """``clip(obs + fgsm_perturbation(...), low, high)``: one white-box FGSM step on ``output``."""
    low, high = _box(bounds)
    return jnp.clip(obs + fgsm_perturbation(output, params, obs, eps, bounds, targeted), low, high)


def make_noise(bounds: Bounds) -> Attack:
    """:func:`uniform_noise` as an :data:`Attack` (``params`` unused)."""
    return lambda params, obs, key, eps: uniform_noise(obs, key, eps, bounds)


def make_fgsm(output: Output, bounds: Bounds, targeted: jax.Array | bool) -> Attack:
    """:func:`fgsm` on ``output`` as an :data:`Attack` (``key`` unused: FGSM is deterministic)."""
    return lambda params, obs, key, eps: fgsm(output, params, obs, eps, bounds, targeted)


def dependency_views(attack: Attack, params: Any, obs: jax.Array, key: jax.Array, eps: jax.Array | float,
                     kind: jax.Array | int) -> tuple[jax.Array, jax.Array]:
    """``(manager_view, worker_view)`` of ``obs`` under dependency type ``kind`` ∈ :data:`TYPES`
    (may be traced): 1 both see one draw, 2 each its own, 3 only the manager's is attacked, 4
    only the worker's. Draws use ``fold_in(key, 0)`` and ``fold_in(key, 1)``."""
    kind = jnp.asarray(kind)
    a = attack(params, obs, jax.random.fold_in(key, 0), eps)
    b = attack(params, obs, jax.random.fold_in(key, 1), eps)
    manager = jnp.where(kind == 4, obs, a)
    worker = jnp.where(kind == 1, a, jnp.where(kind == 2, b, jnp.where(kind == 3, obs, a)))
    return manager, worker
