"""PPO's update, once: `update_epochs` shuffled passes of `num_minibatches` clipped-surrogate
steps (`.losses`) through `clip_by_global_norm → adam`. The flat agent (`.train`) and the HPPO
selector (`hrljax.agents.hrl.selectors`) both learn through it.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import optax

from hrljax.agents.ppo.losses import Batch, ppo_loss
from hrljax.agents.ppo.networks import Networks


def ppo_optimizer(config: Any, num_iterations: int) -> optax.GradientTransformation:
    """`clip_by_global_norm(max_grad_norm)` (none when None) then Adam (`lr`, `adam_eps`),
    its rate falling linearly to 0 over `num_iterations` updates of the whole rollout when
    `anneal_lr` (CleanRL). `config`: a `PPOLearnerConfig`."""
    per_iteration = config.update_epochs * config.num_minibatches

    def learning_rate(count):
        return config.lr * (1.0 - (count // per_iteration) / num_iterations)

    clip = optax.clip_by_global_norm(config.max_grad_norm) if config.max_grad_norm is not None else optax.identity()
    return optax.chain(clip, optax.adam(learning_rate if config.anneal_lr else config.lr, eps=config.adam_eps))


def ppo_update(params: dict[str, Any], opt_state: Any, batch: Batch, keys: jax.Array, nets: Networks,
               tx: optax.GradientTransformation, config: Any):
    """`update_epochs` epochs over `batch` (leaves [N, ...]); epoch i shuffles with `keys[i]`
    ([update_epochs, 2] PRNG keys) and steps once per minibatch of `N / num_minibatches`.

    `params`: `{"actor": ..., "critic": ...}`. `config`: a `PPOLearnerConfig` (`clip_eps`,
    `vf_coef`, `ent_coef`, `clip_value`, `normalise_advantage`, `num_minibatches`).
    Returns `(params, opt_state, logs)`, each log float32 [update_epochs, num_minibatches]:
    `policy_loss`, `value_loss`, `entropy`, `approx_kl`, `clip_fraction`, `loss`, `grad_norm`.
    """
    size = jax.tree.leaves(batch)[0].shape[0]
    minibatch = size // config.num_minibatches

    def step(carry, mb: Batch):
        params, opt_state = carry
        (loss, logs), grads = jax.value_and_grad(ppo_loss, has_aux=True)(
            params, mb, nets, config.clip_eps, config.vf_coef, config.ent_coef, config.clip_value,
            config.normalise_advantage)
        updates, opt_state = tx.update(grads, opt_state, params)
        return (optax.apply_updates(params, updates), opt_state), \
            {**logs, "loss": loss, "grad_norm": optax.global_norm(grads)}

    def epoch(carry, key):
        perm = jax.random.permutation(key, size)
        shuffled = jax.tree.map(lambda x: jnp.reshape(x[perm], (config.num_minibatches, minibatch) + x.shape[1:]),
                                batch)
        return jax.lax.scan(step, carry, shuffled)

    (params, opt_state), logs = jax.lax.scan(epoch, (params, opt_state), keys)
    return params, opt_state, logs
