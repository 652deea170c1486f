"""Observation attacks (the HRL adversarial study §2.3–3.4, docs/studies/hrl.md): pure, jittable, and
vmappable over ε.

Every attack maps float32 [B, obs_dim] observations and a budget `eps` (float32 [], a fraction
of each dimension's range; it may be traced, so a sweep over ε compiles once) to perturbed
observations clipped to the env's declared bounds. Random noise is an `Attack`,
`attack(params, obs, key, eps)` (`make_noise`); FGSM differentiates a network through
its `Heads` (`fgsm_attack`):

* `uniform_noise` (safety): `s' = clip(s + range ⊙ U(−ε, ε))`;
* `fgsm` (security, white-box, one step): `s' = clip(s + ε·range ⊙ sign ∇_s J)`, ascending
  an objective `J` built from the attacked network's `Heads`:

  - targeted (`towards_zero`): `J = −MSE(f(s), 0)`, pushing the output — an actor's
    action or goal, or Q-values — towards zero ("stand still"; the dissertation's Listing 3.2);
  - non-targeted (`untargeted`): the network's own loss, raised. For Q-networks and
    logits, the cross-entropy of `softmax f(s)` against the clean greedy choice (Huang et al.
    2017), which pushes the argmax away from what the clean input gives; for actor–critic levels,
    the actor's loss `−Q(s_clean, μ(s))` (Pattanaik et al. 2018): the action the critic values
    least. The dissertation's DQN listing, `L = −MSE(Q(s), −Q(s))`, has the gradient
    `∝ −Q ∂Q/∂s`, the same sign as the targeted one's, so in one step it is
    the targeted attack again; we use the losses above so that the two can differ.

* `dependency_views`: the four manager–worker "types" of the HRL adversarial study §3.4.2 — (1) the same
  noise to both levels, (2) independent noise to each, (3) the manager only, (4) the worker only.

`range = high − low` per dimension (`hrljax.envs.base.Bounds`). A gradient component
of exactly 0 counts as positive, so every dimension moves by exactly ε·range before clipping.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from hrljax.envs.base import Bounds

Attack = Callable[[Any, jax.Array, jax.Array, jax.Array], jax.Array]
"""`attack(params, obs [B, obs_dim], key, eps []) -> obs' [B, obs_dim]`."""

Output = Callable[[Any, jax.Array], jax.Array]
"""`output(params, obs [B, obs_dim]) -> [B, k]`: a differentiable network output."""

TYPES = (1, 2, 3, 4)
"""Manager–worker dependency types (module docstring)."""


def _box(bounds: Bounds) -> tuple[jax.Array, jax.Array]:
    return jnp.asarray(bounds.low, jnp.float32), jnp.asarray(bounds.high, jnp.float32)


def uniform_noise(obs: jax.Array, key: jax.Array, eps: jax.Array | float, bounds: Bounds) -> jax.Array:
    """`clip(obs + range ⊙ U(−ε, ε), low, high)`, an independent draw per element.

    Args:
      obs: float32 [..., obs_dim] true observations.
      key: PRNG key of the draw.
      eps: budget as a fraction of each dimension's range (float32 [], may be traced).
      bounds: the env's observation bounds (`obs_dim` each).
    """
    low, high = _box(bounds)
    u = jax.random.uniform(key, obs.shape, jnp.float32, minval=-1.0, maxval=1.0)
    return jnp.clip(obs + jnp.asarray(eps, jnp.float32) * (high - low) * u, low, high)


class Heads(NamedTuple):
    """What a gradient attack may differentiate in one network (`Trainer.heads`,
    `Manager.heads`, `Worker.heads`); `params` is whatever the owner passes (its state)."""

    output: Output
    """`output(params, obs [B, obs_dim]) -> [B, k]`: the actor's normalised action or goal, or
    Q-values / logits over `k` discrete choices."""
    discrete: bool = False
    """True when `output` scores discrete choices (the greedy one is its argmax)."""
    critic: Callable[[Any, jax.Array, jax.Array], jax.Array] | None = None
    """`critic(params, obs [B, obs_dim], action [B, k]) -> Q [B]` of a continuous actor; None
    if there is none (then only the targeted attack applies)."""

    @property
    def untargeted(self) -> bool:
        """Whether `untargeted` can be built (discrete scores, or an actor with a critic)."""
        return self.discrete or self.critic is not None


Objective = Callable[[jax.Array], jax.Array]
"""`J(obs [B, obs_dim]) -> []`: what FGSM raises (a sum over independent rows)."""


def towards_zero(heads: Heads, params: Any) -> Objective:
    """Targeted: `J(s) = −Σ_rows mean_k f(s)²`."""
    return lambda s: -jnp.sum(jnp.mean(heads.output(params, s) ** 2, axis=-1))


def untargeted(heads: Heads, params: Any, clean: jax.Array) -> Objective:
    """Non-targeted, around the clean observation `clean` [B, obs_dim]: the cross-entropy
    against the clean greedy choice (discrete), or `−Q(clean, μ(s))` (actor–critic)."""
    if heads.discrete:
        label = jnp.argmax(jax.lax.stop_gradient(heads.output(params, clean)), axis=-1)

        def cross_entropy(s):
            logp = jax.nn.log_softmax(heads.output(params, s), axis=-1)
            return -jnp.sum(jnp.take_along_axis(logp, label[..., None], axis=-1))

        return cross_entropy
    if heads.critic is None:
        raise ValueError("a non-targeted attack on a continuous output needs its critic (Heads.critic)")
    return lambda s: -jnp.sum(heads.critic(params, clean, heads.output(params, s)))


def fgsm_perturbation(objective: Objective, obs: jax.Array, eps: jax.Array | float, bounds: Bounds) -> jax.Array:
    """The FGSM step `ε·range ⊙ sign ∇_s J(obs)` before clipping, float32 [B, obs_dim] (a zero
    gradient component counts as positive)."""
    low, high = _box(bounds)
    grad = jax.grad(objective)(obs)
    return jnp.asarray(eps, jnp.float32) * (high - low) * jnp.where(grad >= 0, 1.0, -1.0)


def fgsm(objective: Objective, obs: jax.Array, eps: jax.Array | float, bounds: Bounds) -> jax.Array:
    """`clip(obs + fgsm_perturbation(...), low, high)`: one white-box FGSM step raising `objective`."""
    low, high = _box(bounds)
    return jnp.clip(obs + fgsm_perturbation(objective, obs, eps, bounds), low, high)


def fgsm_attack(heads: Heads, params: Any, obs: jax.Array, eps: jax.Array | float, bounds: Bounds,
                targeted: jax.Array | bool) -> jax.Array:
    """FGSM on `heads` at `obs`: targeted where `targeted` (may be traced), else non-targeted
    (or targeted again when `heads` has no non-targeted loss; callers check `heads.untargeted`)."""
    if not heads.untargeted:
        return fgsm(towards_zero(heads, params), obs, eps, bounds)
    low, high = _box(bounds)
    to_zero = fgsm_perturbation(towards_zero(heads, params), obs, eps, bounds)
    away = fgsm_perturbation(untargeted(heads, params, obs), obs, eps, bounds)
    return jnp.clip(obs + jnp.where(jnp.asarray(targeted), to_zero, away), low, high)


def make_noise(bounds: Bounds) -> Attack:
    """`uniform_noise` as an `Attack` (`params` unused)."""
    return lambda params, obs, key, eps: uniform_noise(obs, key, eps, bounds)


def dependency_views(attack: Attack, params: Any, obs: jax.Array, key: jax.Array, eps: jax.Array | float,
                     kind: jax.Array | int) -> tuple[jax.Array, jax.Array]:
    """`(manager_view, worker_view)` of `obs` under dependency type `kind` ∈ `TYPES`
    (may be traced): 1 both see one draw, 2 each its own, 3 only the manager's is attacked, 4
    only the worker's. Draws use `fold_in(key, 0)` and `fold_in(key, 1)`."""
    kind = jnp.asarray(kind)
    a = attack(params, obs, jax.random.fold_in(key, 0), eps)
    b = attack(params, obs, jax.random.fold_in(key, 1), eps)
    manager = jnp.where(kind == 4, obs, a)
    worker = jnp.where(kind == 1, a, jnp.where(kind == 2, b, jnp.where(kind == 3, obs, a)))
    return manager, worker
