"""DDPG (hrljax's own, through the agent registry as `make train` uses it) learns direct control
of the first-order plant far past a random policy within a probe-sized budget."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

import hrljax
from hrljax.agents.common.acting import evaluate_trainer
from hrljax.agents.registry import agent

PROBE = dict(num_envs=4, total_steps=6_000, chunk_steps=1_000, learning_starts=500, batch_size=64,
             actor_hidden=(32, 32), critic_hidden=(32, 32), normalise_obs=True)
"""A probe-sized DDPG. Observations are running-normalised: on the raw `(y, ẏ, e)` this budget
leaves the tanh actor saturated at one input limit (return ≈ −726, worse than random)."""


def _random_return(env, key, episodes):
    """Mean return of uniform actions in the env's action box over `episodes` episodes."""
    low, high = env.action_bounds.low, env.action_bounds.high

    def episode(k):
        k_reset, k_act = jax.random.split(k)
        actions = jax.random.uniform(k_act, (env.episode_length, env.action_size), minval=low, maxval=high)
        return jnp.sum(jax.lax.scan(lambda s, a: (env.step(s, a),) * 2, env.reset(k_reset), actions)[1].reward)

    return float(jnp.mean(jax.vmap(episode)(jax.random.split(key, episodes))))


def test_ddpg_on_first_order_beats_a_random_policy_by_a_wide_margin():
    env = hrljax.make("first_order", duration=5.0)  # 50 steps: setpoint 5 from rest
    config_cls, make_train = agent("ddpg")
    trainer = make_train(config_cls(**PROBE), env)
    state, _ = jax.jit(trainer.train)(jax.random.PRNGKey(0))
    learned = float(jnp.mean(evaluate_trainer(trainer, env, state, jax.random.PRNGKey(1), 16).returns))
    random_return = _random_return(env, jax.random.PRNGKey(2), 16)
    # random ≈ −5 per step (y stays near 0); the best policy is ≈ −0.1 per step after a 0.4 s rise
    assert random_return < -150.0, random_return
    assert learned > 0.3 * random_return, (learned, random_return)
    assert learned > -60.0, learned  # within ≈ 1.2 per step of the setpoint on average
    assert np.isfinite(learned)
