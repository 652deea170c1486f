"""Manager–worker selection (HDDPG, HPPO) and rule switching on a probe whose right answer is known.

The probe (`SignProbe`) shows a fair random sign s ∈ {−1, +1} each step and pays +1 when
the env action's first component has that sign; with a worker that always outputs +1 and one
that always outputs −1, the right selector follows the sign (return = episode length) and a
random one earns half of that.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

from hrljax.agents.ddpg import DDPGLearnerConfig
from hrljax.agents.dqn import DQNConfig
from hrljax.agents.hrl.protocol import Manager, Segment, no_learning, selected, selection
from hrljax.agents.hrl.select import (
    HPPO_LEARNER,
    FrozenWorker,
    SelectConfig,
    ensemble_worker,
    make_ddpg_selector,
    make_ppo_selector,
    make_select,
    make_select_train,
    range_edges,
    rule_manager,
    select_from_output,
    threshold_rule,
)
from hrljax.agents.ppo import PPOLearnerConfig
from hrljax.envs.base import Bounds, Env, State

LENGTH = 4
"""Steps per probe episode."""


@struct.dataclass
class SignData:
    """The probe's state."""

    key: jax.Array
    """PRNG key drawing the next sign."""
    t: jax.Array
    """int32 [] steps taken this episode."""


class SignProbe(Env):
    """obs float32 [obs_dim] = (s, 0, …) with s ∈ {−1, +1} (fair, redrawn every step); reward +1 when
    `sign(action[0]) == s` (0 actions earn nothing); terminates after `LENGTH` steps.
    Continuous actions in [−1, 1]^act_dim (only dim 0 is scored)."""

    name = "probe_sign"

    def __init__(self, act_dim: int = 1, obs_dim: int = 1):
        self.act_dim, self.obs_dim = act_dim, obs_dim

    @property
    def observation_bounds(self) -> Bounds:
        return Bounds(low=[-1.0] * self.obs_dim, high=[1.0] * self.obs_dim)

    @property
    def action_bounds(self) -> Bounds:
        return Bounds(low=[-1.0] * self.act_dim, high=[1.0] * self.act_dim)

    @property
    def episode_length(self) -> int:
        return LENGTH

    def _sign(self, key):
        sign = jnp.where(jax.random.bernoulli(key), 1.0, -1.0).astype(jnp.float32)
        return jnp.zeros(self.obs_dim, jnp.float32).at[0].set(sign)

    def reset(self, key, params=None):
        k_obs, k_next = jax.random.split(key)
        zero = jnp.zeros((), jnp.float32)
        return State(data=SignData(key=k_next, t=jnp.zeros((), jnp.int32)), obs=self._sign(k_obs),
                     reward=zero, done=zero, params=self._params(params))

    def step(self, state, action):
        k_obs, k_next = jax.random.split(state.data.key)
        reward = (jnp.asarray(action)[0] * state.obs[0] > 0).astype(jnp.float32)
        t = state.data.t + 1
        return state.replace(data=SignData(key=k_next, t=t), obs=self._sign(k_obs), reward=reward,
                             done=(t >= LENGTH).astype(jnp.float32))


def _constant(value: float, size: int = 1):
    return lambda obs: jnp.full(obs.shape[:-1] + (size,), value, jnp.float32)


PLUS = FrozenWorker("plus", _constant(1.0), obs_index=(0,), action_index=(0,))
MINUS = FrozenWorker("minus", _constant(-1.0), obs_index=(0,), action_index=(0,))
WORKERS = (MINUS, PLUS)  # index 0 acts −1, index 1 acts +1

BASE = dict(num_envs=8, segment_steps=1, total_steps=3_200, chunk_steps=800)
NET = dict(gamma=0.5, actor_hidden=(16, 16), critic_hidden=(16, 16))
DDPG = SelectConfig(**BASE, learner=DDPGLearnerConfig(learning_starts=400, batch_size=64, buffer_size=2_000,
                                                      actor_lr=3e-3, critic_lr=3e-3, tau=0.05,
                                                      exploration_noise=0.3, **NET))
PPO = SelectConfig(**BASE, learner=dataclasses.replace(HPPO_LEARNER, lr=1e-2, num_steps=16, update_epochs=4,
                                                       num_minibatches=4, ent_coef=0.0, **NET))
TINY = DDPGLearnerConfig(actor_hidden=(4,), critic_hidden=(4,))


def random_selector(num_workers: int) -> Manager:
    """A uniformly random choice at every decision, in training and evaluation alike."""

    def act(ms, obs, key):
        return selection(jax.random.randint(key, obs.shape[:-1], 0, num_workers))

    return Manager(init=lambda key: (), propose=lambda ms, obs, key, steps: act(ms, obs, key), act=act,
                   learn=no_learning, learns=False)


# -- output ranges


@pytest.mark.parametrize("k", [2, 3, 4])
def test_equal_ranges_map_to_their_workers(k):
    prefs = (1.0,) * k
    edges = range_edges(prefs)
    np.testing.assert_allclose(edges, np.linspace(-1, 1, k + 1), atol=1e-6)
    centres = (edges[:-1] + edges[1:]) / 2
    np.testing.assert_array_equal(np.asarray(select_from_output(jnp.asarray(centres), prefs)), np.arange(k))
    # Each inner edge starts the upper range; just below it is still the lower one (1e-6 below:
    # the float next to an edge at 0 is a denormal, which XLA on CPU flushes to 0).
    inner = edges[1:-1]
    below = inner - np.float32(1e-6)
    np.testing.assert_array_equal(np.asarray(select_from_output(jnp.asarray(inner), prefs)), np.arange(1, k))
    np.testing.assert_array_equal(np.asarray(select_from_output(jnp.asarray(below), prefs)), np.arange(k - 1))
    ends = np.asarray(select_from_output(jnp.asarray([-1.0, 1.0, -3.0, 3.0]), prefs))
    np.testing.assert_array_equal(ends, [0, k - 1, 0, k - 1])


def test_two_equal_ranges_split_at_zero():
    u = jnp.asarray([-1.0, -0.5, -1e-6, 0.0, 0.5, 1.0])
    np.testing.assert_array_equal(np.asarray(select_from_output(u, (1.0, 1.0))), [0, 0, 0, 1, 1, 1])


def test_preferences_set_range_widths():
    prefs = (1.0, 2.0, 1.0)  # widths 0.5, 1.0, 0.5 → edges −1, −0.5, 0.5, 1
    np.testing.assert_allclose(range_edges(prefs), [-1.0, -0.5, 0.5, 1.0], atol=1e-6)
    u = jnp.asarray([-0.9, -0.51, -0.5, 0.0, 0.49, 0.5, 0.99])
    np.testing.assert_array_equal(np.asarray(select_from_output(u, prefs)), [0, 0, 1, 1, 1, 2, 2])
    # Under uniform u each worker runs with probability p_k / Σ p.
    u = jax.random.uniform(jax.random.PRNGKey(0), (40_000,), minval=-1.0, maxval=1.0)
    share = np.bincount(np.asarray(select_from_output(u, (3.0, 1.0))), minlength=2) / 40_000
    np.testing.assert_allclose(share, [0.75, 0.25], atol=0.01)


@pytest.mark.parametrize("bad", [(), (1.0, 0.0), (1.0, -2.0), (1.0, float("nan"))])
def test_bad_preferences_are_refused(bad):
    with pytest.raises(ValueError, match="preferences"):
        range_edges(bad)
    with pytest.raises(ValueError, match="preferences"):
        SelectConfig(preferences=bad)


# -- the ensemble worker


def test_ensemble_worker_puts_the_selected_action_in_its_slice():
    env = SignProbe(act_dim=5, obs_dim=3)
    arm = FrozenWorker("arm", lambda o: jnp.stack([o[..., 0], -o[..., 1]], -1), obs_index=(2, 0),
                       action_index=(3, 1))
    base = FrozenWorker("base", lambda o: jnp.tanh(o) * 0 + 0.5, obs_index=(1,), action_index=(4,))
    worker = ensemble_worker((arm, base), env)
    obs = jnp.asarray([[0.1, 0.2, 0.3], [0.4, 0.5, 0.6], [-0.7, 0.8, 0.9]])
    goal = selection(jnp.asarray([0, 1, 0]))
    action = np.asarray(worker.act((), obs, goal))
    expected = np.zeros((3, 5), np.float32)
    expected[0, [3, 1]] = [0.3, -0.1]
    expected[1, 4] = 0.5
    expected[2, [3, 1]] = [0.9, 0.7]
    np.testing.assert_allclose(action, expected, atol=1e-6)
    np.testing.assert_array_equal(np.asarray(worker.explore((), obs, goal, jax.random.PRNGKey(0), 0)), action)
    np.testing.assert_array_equal(np.asarray(worker.next_goal(obs, goal, obs)), np.asarray(goal))
    assert worker.learn((), None, None, 0) == ((), {})
    np.testing.assert_allclose(np.asarray(worker.env_action(jnp.asarray(action))), expected, atol=1e-6)


def test_ensemble_worker_checks_indices():
    env = SignProbe(act_dim=2)
    with pytest.raises(ValueError, match="action_index"):
        ensemble_worker((FrozenWorker("w", _constant(0.0), (0,), (2,)),), env)
    with pytest.raises(ValueError, match="obs_index"):
        ensemble_worker((FrozenWorker("w", _constant(0.0), (1,), (0,)),), env)
    with pytest.raises(ValueError, match="unique"):
        ensemble_worker((PLUS, PLUS), env)


# -- the rule


def test_threshold_rule_switches_exactly_at_tau():
    tau = np.float32(0.25)
    rule = threshold_rule(lambda obs: obs[..., 1], float(tau), below=1, above=0)
    just_below = np.nextafter(tau, np.float32(-np.inf), dtype=np.float32)
    obs = jnp.asarray([[9.0, just_below], [9.0, tau], [9.0, 1.0], [9.0, -5.0]])
    np.testing.assert_array_equal(np.asarray(rule(obs)), [1, 0, 0, 1])
    assert rule(obs).dtype == jnp.int32
    by_column = threshold_rule(1, float(tau), below=1, above=0)
    np.testing.assert_array_equal(np.asarray(by_column(obs)), [1, 0, 0, 1])
    manager = rule_manager(rule)
    assert not manager.learns
    np.testing.assert_array_equal(np.asarray(selected(manager.act((), obs, None))), [1, 0, 0, 1])


# -- the managers' mechanics


def test_preferences_bias_both_selectors_at_the_start():
    prefs = (3.0, 1.0)
    ddpg = make_ddpg_selector(DDPG, 1, (MINUS._replace(preference=3.0), PLUS))
    ms = ddpg.init(jax.random.PRNGKey(0))
    obs = jnp.zeros((4_000, 1))
    warm_up = selected(ddpg.propose(ms, obs, jax.random.PRNGKey(1), jnp.int32(0)))
    np.testing.assert_allclose(np.bincount(np.asarray(warm_up), minlength=2) / 4_000, [0.75, 0.25], atol=0.03)
    ppo = make_ppo_selector(dataclasses.replace(PPO, preferences=prefs), 1, 2)
    ms = ppo.init(jax.random.PRNGKey(0))
    first = selected(ppo.propose(ms, obs, jax.random.PRNGKey(2), jnp.int32(0)))
    np.testing.assert_allclose(np.bincount(np.asarray(first), minlength=2) / 4_000, [0.75, 0.25], atol=0.03)
    np.testing.assert_array_equal(np.asarray(selected(ppo.act(ms, obs[:3], None))), 0)


def _segment(key, num_envs):
    k_obs, k_goal = jax.random.split(key)
    obs = jax.random.normal(k_obs, (num_envs, 1))
    z = jnp.zeros(num_envs)
    return Segment(obs=obs, goal=selection(jax.random.randint(k_goal, (num_envs,), 0, 2)), reward=z + 1.0,
                   next_obs=-obs, terminal=z, done=z, worker_obs=obs[:, None], worker_action=obs[:, None],
                   mask=jnp.ones((num_envs, 1)), episode_return=z)


def test_ppo_selector_updates_when_its_rollout_is_full():
    manager = make_ppo_selector(PPO, 1, 2)
    learn = jax.jit(manager.learn)
    ms = manager.init(jax.random.PRNGKey(0))
    for i in range(PPO.learner.num_steps):
        ms, logs = learn(ms, _segment(jax.random.PRNGKey(i), PPO.num_envs), None, jax.random.PRNGKey(100 + i),
                         jnp.int32(0))
        full = i == PPO.learner.num_steps - 1
        assert float(logs["manager_updated"]) == float(full)
        assert np.isfinite(float(logs["manager_policy_loss"])) == full
        assert int(ms.rollout.count) == (0 if full else i + 1)
    assert int(ms.updates) == PPO.learner.update_epochs * PPO.learner.num_minibatches
    with pytest.raises(ValueError, match="num_envs"):
        manager.learn(ms, _segment(jax.random.PRNGKey(0), 3), None, jax.random.PRNGKey(0), jnp.int32(0))


# -- learning on the sign probe


@functools.cache
def _trained(which: str):
    run = make_select(DDPG if which == "ddpg" else PPO, SignProbe(), WORKERS)
    hs, metrics = jax.jit(run.trainer.train)(jax.random.PRNGKey(0))
    return run, hs, metrics


@functools.cache
def _random_return() -> float:
    run = make_select(DDPG, SignProbe(), WORKERS, manager=random_selector(2))
    hs = run.trainer.init(jax.random.PRNGKey(1))
    return float(jnp.mean(jax.jit(run.evaluate, static_argnums=2)(hs, jax.random.PRNGKey(2), 256).returns))


@pytest.mark.parametrize("which", ["ddpg", "ppo"])
def test_selector_learns_to_pick_the_matching_worker(which):
    run, hs, metrics = _trained(which)
    returns = np.asarray(jax.jit(run.evaluate, static_argnums=2)(hs, jax.random.PRNGKey(3), 64).returns)
    random = _random_return()
    assert abs(random - LENGTH / 2) < 0.3, f"a random selector should earn ≈ {LENGTH / 2}, got {random}"
    assert returns.mean() >= LENGTH - 0.25, f"{which}: greedy return {returns.mean()} vs optimum {LENGTH}"
    assert returns.mean() > random + 1.5
    # The greedy choice follows the sign.
    obs = jnp.asarray([[-1.0], [1.0]])
    np.testing.assert_array_equal(np.asarray(selected(run_manager_act(run, hs, obs))), [0, 1])
    assert set(metrics) >= {"episode_return", "steps", "selected_minus", "selected_plus"}
    assert all(np.asarray(v).shape == (run.trainer.num_chunks,) for v in metrics.values())
    assert float(metrics["steps"][-1]) == 3_200
    assert float(metrics["episode_return"][-1]) > float(metrics["episode_return"][0])


def run_manager_act(run, hs, obs):
    """The greedy selection through the trainer's `act` (segment_steps 1): +1 → worker 1."""
    action = run.trainer.act(hs, obs)
    return selection((action[:, 0] > 0).astype(jnp.int32))


def test_rule_manager_gives_the_hand_expected_return():
    follow = rule_manager(threshold_rule(0, 0.0, below=0, above=1))     # s < 0 → minus, else plus
    contrary = rule_manager(threshold_rule(0, 0.0, below=1, above=0))
    config = SelectConfig(num_envs=4, total_steps=64, chunk_steps=32, learner=TINY)
    for manager, expected in ((follow, float(LENGTH)), (contrary, 0.0)):
        trainer = make_select_train(config, SignProbe(), WORKERS, manager=manager)
        hs, metrics = jax.jit(trainer.train)(jax.random.PRNGKey(0))
        np.testing.assert_array_equal(np.asarray(metrics["episode_return"]), expected)
        np.testing.assert_array_equal(np.asarray(metrics["episodes"]), 32 / LENGTH)
        evaluate = make_select(config, SignProbe(), WORKERS, manager=manager).evaluate
        returns = evaluate(hs, jax.random.PRNGKey(1), 8).returns
        np.testing.assert_array_equal(np.asarray(returns), expected)
        if "evaluate" in type(trainer)._fields:  # the Trainer carries it too where it has the field
            np.testing.assert_array_equal(np.asarray(trainer.evaluate(hs, jax.random.PRNGKey(1), 8).returns), expected)


def test_config_checks_name_the_field():
    with pytest.raises(ValueError, match="SelectConfig.learner"):
        SelectConfig(learner=DQNConfig())
    with pytest.raises(ValueError, match="chunk_steps"):
        SelectConfig(num_envs=3, chunk_steps=100)
    with pytest.raises(ValueError, match="num_minibatches"):
        SelectConfig(num_envs=3, chunk_steps=99, learner=dataclasses.replace(HPPO_LEARNER, num_steps=5,
                                                                             num_minibatches=4))
    with pytest.raises(ValueError, match="learner.normalise_obs"):
        SelectConfig(learner=PPOLearnerConfig())
    trainer = make_select_train(SelectConfig(segment_steps=2, chunk_steps=10), SignProbe(), WORKERS,
                                manager=rule_manager(threshold_rule(0, 0.0, 0, 1)))
    with pytest.raises(NotImplementedError, match="evaluate"):
        trainer.act(None, jnp.zeros((1, 1)))


def test_a_selector_deciding_every_second_step_holds_its_choice_in_per_step_episodes():
    """`greedy_policy` (what the orchard's metrics and videos use when `trainer.act` is
    not the whole policy): the rule picks right at steps 0 and 2, and its choice is held at the
    fresh signs of steps 1 and 3."""
    from hrljax.agents.hrl.rollout import acts_on_observation, greedy_policy
    from hrljax.eval.episodes import episode_metrics

    follow = rule_manager(threshold_rule(0, 0.0, below=0, above=1))
    config = SelectConfig(num_envs=4, total_steps=64, chunk_steps=32, segment_steps=2, learner=TINY)
    trainer = make_select_train(config, SignProbe(), WORKERS, manager=follow)
    every_step = make_select_train(dataclasses.replace(config, segment_steps=1), SignProbe(), WORKERS, manager=follow)
    assert not acts_on_observation(trainer) and acts_on_observation(every_step)
    hs = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    policy = greedy_policy(trainer.levels, 1, int(hs.goal.shape[-1])).given(hs)
    record = lambda state, action, nxt: {"sign": state.obs[0], "action": action[0], "reward": nxt.reward}  # noqa: E731
    out = jax.jit(lambda k: episode_metrics(SignProbe(), policy, k, 200, record=record))(jax.random.PRNGKey(3))
    sign, action, reward = (np.asarray(out["trace"][k]) for k in ("sign", "action", "reward"))
    np.testing.assert_array_equal(reward[:, [0, 2]], 1.0)  # decided on the sign it sees
    np.testing.assert_array_equal(action[:, 1], action[:, 0])  # held for the second step
    np.testing.assert_array_equal(action[:, 3], action[:, 2])
    np.testing.assert_array_equal(reward[:, [1, 3]], (sign[:, [1, 3]] * action[:, [1, 3]] > 0))
    assert 0.35 < reward[:, [1, 3]].mean() < 0.65  # a fresh sign, so right about half the time
    np.testing.assert_allclose(np.asarray(out["return"]), reward.sum(1))
