"""DDPG and TD3 on probe environments whose right answers are known (rejax / cleanrl style)."""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hrljax
from hrljax.agents.ddpg import DDPGConfig, make_train
from hrljax.agents.td3 import TD3Config

GAMMA = 0.9
TINY = dict(num_envs=4, total_steps=3_600, chunk_steps=1_200, learning_starts=200, batch_size=32,
            buffer_size=2_000, gamma=GAMMA, actor_lr=3e-3, critic_lr=3e-3, tau=0.05,
            actor_hidden=(32, 32), critic_hidden=(32, 32), updates_per_step=2)
CONFIGS = {"ddpg": DDPGConfig(**TINY), "td3": TD3Config(**TINY)}


@functools.cache
def _trained(algo: str, probe: str, seed: int = 0):
    env = hrljax.make(probe)
    trainer = make_train(CONFIGS[algo], env)
    state, metrics = jax.jit(trainer.train)(jax.random.PRNGKey(seed))
    return env, trainer, state, metrics


def _q(trainer, state, obs, action):
    """Critic 0's value at normalised `action`."""
    return trainer.networks.critic.apply(state.learner.critic, jnp.asarray(obs), jnp.asarray(action))[0]


@pytest.mark.parametrize("algo", sorted(CONFIGS))
def test_constant_reward_gives_q_one(algo):
    _, trainer, state, _ = _trained(algo, "probe_constant")
    actions = jnp.linspace(-1, 1, 9)[:, None]
    q = _q(trainer, state, jnp.zeros((9, 1)), actions)
    np.testing.assert_allclose(np.asarray(q), 1.0, atol=0.1)


@pytest.mark.parametrize("algo", sorted(CONFIGS))
def test_observation_dependent_reward(algo):
    _, trainer, state, _ = _trained(algo, "probe_obs_reward")
    obs = jnp.array([[-1.0], [1.0]])
    q = _q(trainer, state, obs, jnp.zeros((2, 1)))
    np.testing.assert_allclose(np.asarray(q), [-1.0, 1.0], atol=0.15)


@pytest.mark.parametrize("algo", sorted(CONFIGS))
def test_two_steps_discounted(algo):
    _, trainer, state, _ = _trained(algo, "probe_two_step")
    q = _q(trainer, state, jnp.array([[0.0], [1.0]]), jnp.zeros((2, 1)))
    np.testing.assert_allclose(np.asarray(q), [GAMMA, 1.0], atol=0.15)


@pytest.mark.parametrize("algo", sorted(CONFIGS))
def test_policy_learns_the_rewarded_action(algo):
    env, trainer, state, metrics = _trained(algo, "probe_action_reward")
    action = trainer.act(state, jnp.zeros((1, 1)))
    assert float(action[0, 0]) > 0.8, f"{algo} acts {float(action[0, 0])}, the optimum is +1"
    assert float(metrics["episode_return"][-1]) > 0.6


def test_same_seed_same_parameters_other_seed_different():
    env = hrljax.make("probe_constant")
    trainer = make_train(CONFIGS["td3"], env)
    train = jax.jit(trainer.train)
    a, b, c = (train(jax.random.PRNGKey(s))[0].learner.actor for s in (0, 0, 1))
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert any(not np.array_equal(np.asarray(x), np.asarray(z)) for x, z in zip(jax.tree.leaves(a), jax.tree.leaves(c)))


def test_seeds_vmap_like_separate_runs():
    env = hrljax.make("probe_constant")
    trainer = make_train(CONFIGS["ddpg"], env)
    keys = jax.random.split(jax.random.PRNGKey(5), 2)
    both, _ = jax.jit(jax.vmap(trainer.train))(keys)
    one, _ = jax.jit(trainer.train)(keys[1])
    for x, y in zip(jax.tree.leaves(both.learner.critic), jax.tree.leaves(one.learner.critic)):
        # Batched matmuls round differently; 3,000 Adam steps amplify that to ~3e-4. A seed mix-up
        # would differ by the weights' own scale (~0.1).
        np.testing.assert_allclose(np.asarray(x[1]), np.asarray(y), rtol=1e-2, atol=2e-3)


def test_discrete_env_rejected():
    with pytest.raises(ValueError, match="continuous actions"):
        make_train(CONFIGS["ddpg"], hrljax.make("probe_constant", discrete=True))


@pytest.mark.parametrize("field, value, pattern", [
    ("actor_lr", -1e-3, r"DDPGConfig.actor_lr=-0.001: must be a finite number > 0"),
    ("gamma", 1.5, r"DDPGConfig.gamma=1.5: must be a finite number in \[0, 1\]"),
    ("noise", "pink", "noise must be 'gaussian' or 'ou'"),
    ("exploration_noise_final", -0.1, "exploration_noise_final=-0.1"),
])
def test_bad_config_names_field(field, value, pattern):
    with pytest.raises(ValueError, match=pattern):
        DDPGConfig(**{field: value})


def test_exploration_noise_decays_linearly_to_its_final_value():
    """`noise_std`: the start value up to `learning_starts`, then a straight line to
    `exploration_noise_final` at `total_steps`; constant when that is None. And it is the
    noise the run explores with: at the end, with a final std of 0, the stored action is greedy."""
    from hrljax.agents.ddpg.train import noise_std

    cfg = DDPGConfig(**dict(TINY, exploration_noise=0.4, exploration_noise_final=0.0))
    span = cfg.total_steps - cfg.learning_starts
    for steps, want in ((0, 0.4), (cfg.learning_starts, 0.4), (cfg.learning_starts + span // 2, 0.2),
                        (cfg.total_steps, 0.0), (2 * cfg.total_steps, 0.0)):
        np.testing.assert_allclose(float(noise_std(cfg, jnp.int32(steps), cfg.total_steps)), want, atol=1e-6)
    constant = DDPGConfig(**dict(TINY, exploration_noise=0.4))
    assert float(noise_std(constant, jnp.int32(cfg.total_steps), cfg.total_steps)) == pytest.approx(0.4)
    # a decay length of its own: the final std that many steps after learning_starts
    short = dataclasses.replace(cfg, exploration_decay_steps=span // 4)
    np.testing.assert_allclose(float(noise_std(short, jnp.int32(cfg.learning_starts + span // 8), cfg.total_steps)),
                               0.2, atol=1e-6)
    assert float(noise_std(short, jnp.int32(cfg.learning_starts + span // 4), cfg.total_steps)) == pytest.approx(0.0)

    env = hrljax.make("probe_obs_reward")
    for c, greedy in ((cfg, True), (constant, False)):
        trainer = make_train(c, env)
        ts = trainer.init(jax.random.PRNGKey(0))
        ts = ts.replace(steps=jnp.int32(c.total_steps))  # the very end of the schedule
        first = int(ts.buffer.position)
        after, _ = jax.jit(trainer.chunk)(ts)
        stored = np.asarray(after.buffer.data.action[first:first + c.num_envs])
        want = np.asarray(trainer.networks.actor.apply(ts.learner.actor, ts.env_state.obs))
        assert np.allclose(stored, want, atol=1e-5) == greedy


def test_preact_penalty_pulls_a_saturated_actor_back():
    """A critic that wants a > 1 drives the tanh actor into saturation, where the Q gradient dies;
    the pre-tanh penalty still pulls the pre-activation back, and with weight 0 the loss is the
    plain −Q(s, μ(s))."""
    from hrljax.agents.common.replay import Transition
    from hrljax.agents.ddpg.losses import actor_loss
    from hrljax.agents.ddpg.networks import init_params, make_networks

    nets = make_networks(1, (8,), (8,), twin=False)
    actor, critic = init_params(nets, jax.random.PRNGKey(0), 2, 1)
    # the actor's last bias at +20: tanh(≈20) = 1.0 in float32, so no Q gradient reaches it
    actor = jax.tree_util.tree_map_with_path(
        lambda path, x: x + 20.0 if "Dense_1" in jax.tree_util.keystr(path) and "bias" in jax.tree_util.keystr(path)
        else x, actor)
    obs = jnp.zeros((4, 2))
    batch = Transition(obs=obs, action=jnp.zeros((4, 1)), reward=jnp.zeros(4), next_obs=obs, terminal=jnp.zeros(4))
    bias = lambda g: g["params"]["MLP_0"]["Dense_1"]["bias"]  # noqa: E731
    g0 = bias(jax.grad(actor_loss)(actor, critic, batch, nets))
    g1 = bias(jax.grad(actor_loss)(actor, critic, batch, nets, 0.1))
    assert float(jnp.abs(g0[0])) < 1e-6
    assert float(g1[0]) == pytest.approx(2 * 0.1 * 20.0, rel=0.05)  # d(0.1·x²)/dx at x ≈ 20
    q = nets.critic.apply(critic, obs, nets.actor.apply(actor, obs))[0]
    assert float(actor_loss(actor, critic, batch, nets)) == pytest.approx(-float(jnp.mean(q)), abs=1e-6)


def test_normalised_observations_are_what_the_networks_see():
    """`normalise_obs`: the run's statistics are those of the observations it saw (U(−1, 1):
    mean 0, variance 1/3), the policy acts on the normalised observation, and it still learns
    the probe's answer a = sign(obs). Without it the state holds no statistics."""
    from hrljax.agents.common.normalise import normalise

    env = hrljax.make("probe_obs_action")
    cfg = DDPGConfig(**dict(TINY, normalise_obs=True))
    trainer = make_train(cfg, env)
    state, _ = jax.jit(trainer.train)(jax.random.PRNGKey(0))
    stats = state.obs_stats
    np.testing.assert_allclose(float(stats.count), cfg.total_steps + cfg.num_envs, rtol=1e-4)
    np.testing.assert_allclose(np.asarray(stats.mean), 0.0, atol=0.05)
    np.testing.assert_allclose(np.asarray(stats.var), 1.0 / 3.0, atol=0.04)
    obs = jnp.array([[-0.5], [0.5]])
    want = trainer.networks.actor.apply(state.learner.actor, normalise(stats, obs))
    np.testing.assert_allclose(np.asarray(trainer.act(state, obs)), np.asarray(want), atol=1e-6)
    assert not np.allclose(np.asarray(want), np.asarray(trainer.networks.actor.apply(state.learner.actor, obs)))
    action = np.asarray(trainer.act(state, obs))[:, 0]
    assert action[0] < -0.5 and action[1] > 0.5, f"acts {action}, the optimum is sign(obs)"
    assert make_train(CONFIGS["ddpg"], env).init(jax.random.PRNGKey(0)).obs_stats is None
