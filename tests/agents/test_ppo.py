"""PPO, continuous and discrete, on probe environments whose right answers are known (rejax /
cleanrl style). GAE with λ < 1 has the same fixed point for V as the λ = 1 return, so the
critic must still reach V = E[discounted return] exactly on these deterministic probes."""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hrljax
from hrljax.agents.ppo import PPOConfig, make_train, value

GAMMA = 0.9
CONFIG = PPOConfig(num_envs=8, num_steps=16, total_steps=4_096, chunk_steps=1_024, lr=3e-3, anneal_lr=False,
                   gamma=GAMMA, update_epochs=4, num_minibatches=4, actor_hidden=(32, 32),
                   critic_hidden=(32, 32))
VARIANTS = {"continuous": False, "discrete": True}


@functools.cache
def _setup(variant: str, probe: str):
    """`(env, trainer, jitted train)`, built and compiled once per session."""
    env = hrljax.make(probe, discrete=VARIANTS[variant])
    trainer = make_train(CONFIG, env)
    return env, trainer, jax.jit(trainer.train)


@functools.cache
def _trained(variant: str, probe: str, seed: int = 0):
    env, trainer, train = _setup(variant, probe)
    state, metrics = train(jax.random.PRNGKey(seed))
    return env, trainer, state, metrics


def _v(trainer, state, obs):
    return np.asarray(value(trainer.networks, state, jnp.asarray(obs, jnp.float32)))


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_constant_reward_gives_v_one(variant):
    _, trainer, state, _ = _trained(variant, "probe_constant")
    np.testing.assert_allclose(_v(trainer, state, [[0.0]]), [1.0], atol=0.1)


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_observation_dependent_reward(variant):
    _, trainer, state, _ = _trained(variant, "probe_obs_reward")
    np.testing.assert_allclose(_v(trainer, state, [[-1.0], [1.0]]), [-1.0, 1.0], atol=0.1)


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_two_steps_discounted(variant):
    _, trainer, state, _ = _trained(variant, "probe_two_step")
    np.testing.assert_allclose(_v(trainer, state, [[0.0], [1.0]]), [GAMMA, 1.0], atol=0.1)


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_policy_learns_the_rewarded_action(variant):
    _, trainer, state, metrics = _trained(variant, "probe_action_reward")
    action = trainer.act(state, jnp.zeros((1, 1)))
    if variant == "discrete":
        assert action.dtype == jnp.int32 and action.shape == (1,)
        assert int(action[0]) == 1, f"discrete PPO picks action {int(action[0])}, the rewarded one is 1"
    else:
        assert action.shape == (1, 1)
        assert float(action[0, 0]) > 0.8, f"continuous PPO acts {float(action[0, 0])}, the optimum is +1"
    assert float(metrics["episode_return"][-1]) > 0.6


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_metrics_finite(variant):
    _, trainer, _, metrics = _trained(variant, "probe_action_reward")
    for name in ["loss", "policy_loss", "value_loss", "entropy", "approx_kl", "grad_norm"]:
        assert metrics[name].shape == (trainer.num_chunks,)
        assert np.all(np.isfinite(np.asarray(metrics[name]))), name
    assert int(metrics["steps"][-1]) == CONFIG.total_steps


def test_same_seed_same_parameters_other_seed_different():
    _, _, train = _setup("continuous", "probe_action_reward")
    a = _trained("continuous", "probe_action_reward")[2]
    b, c = (train(jax.random.PRNGKey(s))[0] for s in (0, 1))
    for x, y in zip(jax.tree.leaves((a.actor, a.critic)), jax.tree.leaves((b.actor, b.critic))):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert any(not np.array_equal(np.asarray(x), np.asarray(z))
               for x, z in zip(jax.tree.leaves(a.actor), jax.tree.leaves(c.actor)))


def test_seeds_vmap_like_separate_runs():
    # Without advantage normalisation: once V is learned, a probe's advantages are ~1e-7 rounding
    # noise, and standardising them blows that noise up to unit scale, so batched and unbatched
    # runs drift apart chaotically (by ~0.1) even though both are right. Discrete only, to keep
    # the file fast (the continuous variant matches as closely, ~1e-6).
    config = dataclasses.replace(CONFIG, normalise_advantage=False)
    trainer = make_train(config, hrljax.make("probe_obs_reward", discrete=True))
    keys = jax.random.split(jax.random.PRNGKey(5), 2)
    both, _ = jax.jit(jax.vmap(trainer.train))(keys)
    train = jax.jit(trainer.train)
    for i in range(2):
        one, _ = train(keys[i])
        for x, y in zip(jax.tree.leaves((both.actor, both.critic)), jax.tree.leaves((one.actor, one.critic))):
            # Batched matmuls round differently and hundreds of Adam steps amplify it; a seed
            # mix-up would differ by the weights' own scale (~0.1).
            np.testing.assert_allclose(np.asarray(x[i]), np.asarray(y), rtol=1e-2, atol=2e-3)


@pytest.mark.parametrize("field, value_, pattern", [
    ("lr", -1.0, "lr must be > 0, got -1"),
    ("gamma", 1.5, r"gamma must be in \[0, 1\]"),
    ("gae_lambda", -0.1, r"gae_lambda must be in \[0, 1\]"),
    ("ent_coef", -0.01, "ent_coef must be >= 0"),
    ("clip_eps", 0.0, "clip_eps must be > 0"),
    ("num_minibatches", 3, r"num_minibatches \(3\) must divide"),
    ("chunk_steps", 1_000, r"chunk_steps \(1000\) must be a multiple"),
    ("actor_hidden", (), "actor_hidden must be non-empty"),
])
def test_bad_config_names_field(field, value_, pattern):
    with pytest.raises(ValueError, match=pattern):
        PPOConfig(**{field: value_})
