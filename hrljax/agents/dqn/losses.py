"""DQN's TD loss with the double-Q target (van Hasselt et al. 2016):

`y = r + γ (1 − terminal) · Q_target(s', argmax_a Q_online(s', a))` — the online network picks
the next action and the target network values it; with `double=False` it is Mnih et al.'s
`max_a Q_target(s', a)`. The loss is the mean squared (CleanRL) or Huber (SB3, δ = 1) TD error.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax

from hrljax.agents.common.replay import Transition
from hrljax.agents.dqn.networks import Networks


def q_target(next_q_online: jax.Array, next_q_target: jax.Array, reward: jax.Array, terminal: jax.Array,
             gamma: float | jax.Array, double: bool = True) -> jax.Array:
    """The regression target y, float32 [B].

    Args:
      next_q_online: float32 [B, A] — Q_online(s', ·) (used only to pick the action when `double`).
      next_q_target: float32 [B, A] — Q_target(s', ·).
      reward: float32 [B]; terminal: float32 [B] — 1.0 only on true terminations.
      gamma: discount in [0, 1] (may be traced).
      double: double DQN (online argmax, target value) instead of `max_a Q_target`.
    """
    if double:
        best = jnp.argmax(next_q_online, axis=-1)
        next_q = jnp.take_along_axis(next_q_target, best[..., None], axis=-1)[..., 0]
    else:
        next_q = jnp.max(next_q_target, axis=-1)
    return reward + gamma * (1.0 - terminal) * next_q


def q_loss(params, target_params, batch: Transition, nets: Networks, gamma: float, loss: str,
           double: bool):
    """Mean TD loss over the batch; returns `(loss, mean Q(s, a))`.

    `batch`: Transition with leading [B] axis; `action` int32 [B]; `loss` "mse" or "huber".
    """
    q_all = nets.q.apply(params, batch.obs)
    q = jnp.take_along_axis(q_all, batch.action.astype(jnp.int32)[:, None], axis=-1)[:, 0]
    next_online = nets.q.apply(params, batch.next_obs)
    next_target = nets.q.apply(target_params, batch.next_obs)
    target = jax.lax.stop_gradient(
        q_target(next_online, next_target, batch.reward, batch.terminal, gamma, double))
    td = q - target
    per_item = optax.huber_loss(td, delta=1.0) if loss == "huber" else jnp.square(td)
    return jnp.mean(per_item), jnp.mean(q)
