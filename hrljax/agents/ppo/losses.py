"""The PPO objective (Schulman et al. 2017, as in CleanRL's `ppo_continuous_action.py`):

`L = −mean min(ρ A, clip(ρ, 1 ± ε) A) + c_v · L_V − c_e · mean H(π)` with
`ρ = π(a|s) / π_old(a|s)`, advantages optionally normalised per minibatch, and
`L_V = ½ mean max((V − R)², (V_old + clip(V − V_old, ±ε) − R)²)` when the value loss is
clipped (`½ mean (V − R)²` otherwise).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from hrljax.agents.ppo.networks import Networks, log_prob_entropy


@struct.dataclass
class Batch:
    """Rollout samples ready for the update; every leaf has the same leading axes [N]."""

    obs: jax.Array
    """float32 [N, obs_dim] — network input (already normalised) the action was taken from."""
    action: jax.Array
    """float32 [N, act_dim] unclipped sample (continuous) or int32 [N] index (discrete)."""
    log_prob: jax.Array
    """float32 [N] — log π_old(action | obs) at collection time."""
    value: jax.Array
    """float32 [N] — V_old(obs) at collection time."""
    advantage: jax.Array
    """float32 [N] — GAE advantage."""
    target: jax.Array
    """float32 [N] — value target `advantage + value` (the λ-return)."""


def ppo_loss(params: dict[str, Any], batch: Batch, nets: Networks, clip_eps: float, vf_coef: float,
             ent_coef: float, clip_value: bool, normalise_advantage: bool):
    """The total loss of one minibatch and its parts.

    Args:
      params: `{"actor": ..., "critic": ...}`.
      batch: one minibatch, leading axis [M].
      nets: the modules.
      clip_eps: surrogate (and value) clip ε.
      vf_coef: value-loss coefficient c_v.
      ent_coef: entropy-bonus coefficient c_e.
      clip_value: clip the value update around V_old.
      normalise_advantage: standardise advantages within the minibatch.

    Returns:
      `(loss, metrics)`; metrics are float32 [] (policy_loss, value_loss, entropy,
      approx_kl, clip_fraction).
    """
    log_prob, entropy = log_prob_entropy(nets, params["actor"], batch.obs, batch.action)
    log_ratio = log_prob - batch.log_prob
    ratio = jnp.exp(log_ratio)
    adv = batch.advantage
    if normalise_advantage:
        adv = (adv - jnp.mean(adv)) / (jnp.std(adv) + 1e-8)
    surrogate = jnp.minimum(ratio * adv, jnp.clip(ratio, 1.0 - clip_eps, 1.0 + clip_eps) * adv)
    policy_loss = -jnp.mean(surrogate)

    value = nets.critic.apply(params["critic"], batch.obs)
    value_loss = jnp.square(value - batch.target)
    if clip_value:
        clipped = batch.value + jnp.clip(value - batch.value, -clip_eps, clip_eps)
        value_loss = jnp.maximum(value_loss, jnp.square(clipped - batch.target))
    value_loss = 0.5 * jnp.mean(value_loss)

    entropy = jnp.mean(entropy)
    loss = policy_loss + vf_coef * value_loss - ent_coef * entropy
    metrics = {
        "policy_loss": policy_loss, "value_loss": value_loss, "entropy": entropy,
        "approx_kl": jax.lax.stop_gradient(jnp.mean((ratio - 1.0) - log_ratio)),
        "clip_fraction": jax.lax.stop_gradient(jnp.mean(jnp.abs(ratio - 1.0) > clip_eps)),
    }
    return loss, metrics
