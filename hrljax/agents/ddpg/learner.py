"""The DDPG/TD3 learner: networks, targets, optimisers and one gradient update, with no env.

Both the flat agents (`hrljax.agents.ddpg.train`) and every level of a hierarchy
(`hrljax.agents.hrl`) learn through this one piece, so TD3's update exists once. A
learner sees normalised actions in [−1, 1]; mapping them to an env's (or a goal space's) range
is the caller's business.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax
from flax import struct

from hrljax.agents.common.replay import Transition
from hrljax.agents.common.targets import polyak
from hrljax.agents.ddpg import losses
from hrljax.agents.ddpg.networks import Networks, init_params, make_networks
from hrljax.attacks import Heads
from hrljax.batching import seed_schedule


@struct.dataclass
class LearnerState:
    """Parameters, targets and optimiser states of one actor–critic."""

    actor: Any
    """Actor parameters."""
    critic: Any
    """Critic parameters (leading critic axis inside the twin module)."""
    actor_target: Any
    """Target actor parameters."""
    critic_target: Any
    """Target critic parameters."""
    actor_opt: Any
    """Adam state of the actor."""
    critic_opt: Any
    """Adam state of the critic."""
    updates: jax.Array
    """int32 [] critic updates so far (the actor and targets move every `policy_delay`)."""


class Learner(NamedTuple):
    """`make_learner`'s result: pure functions over `LearnerState`."""

    init: Callable[[jax.Array], LearnerState]
    """`init(key) -> LearnerState` (targets start equal to the online networks)."""
    update: Callable[[LearnerState, Transition, jax.Array], tuple[LearnerState, dict]]
    """`update(ls, batch [batch_size], key) -> (ls, {"critic_loss", "actor_loss", "q"})`;
    `actor_loss` is NaN on updates that skip the actor (policy delay)."""
    act: Callable[[LearnerState, jax.Array], jax.Array]
    """`act(ls, obs [..., obs_dim]) -> action [..., act_dim]` in [−1, 1] (deterministic)."""
    networks: Networks
    """The flax modules."""


def make_learner(config: Any, obs_dim: int, act_dim: int, preact_penalty: float = 0.0) -> Learner:
    """A DDPG/TD3 learner for `obs_dim` inputs and `act_dim` actions.

    `config` supplies `actor_hidden`, `critic_hidden`, `twin_critics`, `actor_lr`,
    `critic_lr`, `gamma`, `tau`, `policy_delay`, `target_noise` and
    `target_noise_clip` (as `DDPGConfig` documents them).
    `preact_penalty`: weight of the actor's pre-tanh penalty (`actor_loss`; 0: none).
    """
    nets = make_networks(act_dim, config.actor_hidden, config.critic_hidden, config.twin_critics)
    actor_tx, critic_tx = optax.adam(config.actor_lr), optax.adam(config.critic_lr)

    def init(key: jax.Array) -> LearnerState:
        actor, critic = init_params(nets, key, obs_dim, act_dim)
        return LearnerState(actor=actor, critic=critic, actor_target=actor, critic_target=critic,
                            actor_opt=actor_tx.init(actor), critic_opt=critic_tx.init(critic),
                            updates=jnp.zeros((), jnp.int32))

    def update(ls: LearnerState, batch: Transition, key: jax.Array):
        (c_loss, q), grads = jax.value_and_grad(losses.critic_loss, has_aux=True)(
            ls.critic, ls.actor_target, ls.critic_target, batch, key, nets, config.gamma,
            config.target_noise, config.target_noise_clip)
        c_updates, critic_opt = critic_tx.update(grads, ls.critic_opt, ls.critic)
        ls = ls.replace(critic=optax.apply_updates(ls.critic, c_updates), critic_opt=critic_opt,
                        updates=ls.updates + 1)

        def actor_step(ls):
            a_loss, a_grads = jax.value_and_grad(losses.actor_loss)(ls.actor, ls.critic, batch, nets, preact_penalty)
            a_updates, actor_opt = actor_tx.update(a_grads, ls.actor_opt, ls.actor)
            actor = optax.apply_updates(ls.actor, a_updates)
            return ls.replace(actor=actor, actor_opt=actor_opt,
                              actor_target=polyak(ls.actor_target, actor, config.tau),
                              critic_target=polyak(ls.critic_target, ls.critic, config.tau)), a_loss

        ls, a_loss = jax.lax.cond(seed_schedule(ls.updates % config.policy_delay == 0), actor_step,
                                  lambda ls: (ls, jnp.float32(jnp.nan)), ls)
        return ls, {"critic_loss": c_loss, "actor_loss": a_loss, "q": q}

    def act(ls: LearnerState, obs: jax.Array) -> jax.Array:
        return nets.actor.apply(ls.actor, obs)

    return Learner(init=init, update=update, act=act, networks=nets)


def attack_heads(learner: Learner, state_of: Callable[[Any], LearnerState] = lambda p: p,
                 inputs: Callable[[Any, jax.Array], jax.Array] = lambda p, obs: obs) -> Heads:
    """This actor–critic's `Heads` for gradient attacks: the actor's
    normalised action and critic 0's Q, on `inputs(params, obs)` (e.g. a level's view of the
    observation plus its goal) with the `LearnerState` `state_of(params)`."""

    def output(p, obs):
        return learner.act(state_of(p), inputs(p, obs))

    def critic(p, obs, action):
        return learner.networks.critic.apply(state_of(p).critic, inputs(p, obs), action)[0]

    return Heads(output=output, critic=critic)
