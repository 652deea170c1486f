"""DDPG losses, with TD3's two additions as options (twin critics are a network choice):

* the critic regresses on `y = r + γ (1 − terminal) · min_i Q'_i(s', μ'(s') + ε)` — a single
  critic makes the min a no-op (DDPG); target policy smoothing `ε = clip(N(0, σ̃), ±c)` is
  off when `σ̃ = 0` (DDPG);
* the actor climbs critic 0: `−mean Q_0(s, μ(s))`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from hrljax.agents.common.replay import Transition
from hrljax.agents.ddpg.networks import Networks


def critic_loss(critic_params, actor_target, critic_target, batch: Transition, key: jax.Array,
                nets: Networks, gamma: float, target_noise: float, target_noise_clip: float):
    """Mean squared TD error summed over critics; returns `(loss, mean Q)`.

    `batch`: Transition with leading [batch] axis; actions normalised to [−1, 1].
    """
    next_action = nets.actor.apply(actor_target, batch.next_obs)
    noise = jnp.clip(target_noise * jax.random.normal(key, next_action.shape), -target_noise_clip,
                     target_noise_clip)
    next_action = jnp.clip(next_action + noise, -1.0, 1.0)
    next_q = jnp.min(nets.critic.apply(critic_target, batch.next_obs, next_action), axis=0)
    target = jax.lax.stop_gradient(batch.reward + gamma * (1.0 - batch.terminal) * next_q)
    q = nets.critic.apply(critic_params, batch.obs, batch.action)
    return jnp.sum(jnp.mean((q - target[None]) ** 2, axis=-1)), jnp.mean(q)


def actor_loss(actor_params, critic_params, batch: Transition, nets: Networks, preact_penalty: float = 0.0):
    """Deterministic policy gradient objective `−mean Q_0(s, μ(s))`, plus `preact_penalty` ×
    the mean square of the actor's pre-tanh output: a saturated tanh passes almost no gradient,
    so an actor driven deep into it cannot come back; the penalty keeps it out."""
    pre = nets.actor.apply(actor_params, batch.obs, pre_tanh=True)
    loss = -jnp.mean(nets.critic.apply(critic_params, batch.obs, jnp.tanh(pre))[0])
    return loss + preact_penalty * jnp.mean(jnp.sum(pre ** 2, axis=-1)) if preact_penalty else loss
