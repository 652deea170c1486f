"""HIRO and the goal-setting managers: goal algebra, off-policy correction, managers' goals, the
frozen-worker regime, the nested-scan rollout against a Python loop, and learning on
`probe_goal` (where only a hierarchy whose worker follows its goals can score)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hrljax
from hrljax.agents.common.acting import EpisodeStats
from hrljax.agents.hrl import hiro, hiro_managers, levels
from hrljax.agents.hrl.goals import (
    candidate_goals,
    correction_scores,
    from_goal,
    goal_transition,
    intrinsic_reward,
    relabel,
    to_goal,
)
from hrljax.agents.hrl.hiro import (
    DQNManagerConfig,
    HIROBlendConfig,
    HIROConfig,
    HIRODQNConfig,
    HIROPheromoneConfig,
    HIRORandomConfig,
    TD3ManagerConfig,
    grid_goals,
    make_random_manager,
    make_train,
)
from hrljax.agents.hrl.rollout import HierarchyState, make_segment
from hrljax.agents.td3 import TD3LearnerConfig
from hrljax.envs.base import Bounds, Hierarchy
from hrljax.envs.wrappers import wrap

TOP = dict(num_envs=8, segment_steps=5, chunk_steps=4_000)
LEVEL = dict(learning_starts=2_000, batch_size=64, updates_per_step=1, buffer_size=20_000, actor_hidden=(32, 32),
             critic_hidden=(32, 32), actor_lr=1e-3, critic_lr=1e-3)
"""Test-sized settings of the hierarchy (`TOP`) and of each level that learns (`LEVEL`)."""
CLASSES = {"td3": HIROConfig, "dqn": HIRODQNConfig, "random": HIRORandomConfig, "pheromone": HIROPheromoneConfig,
           "blend": HIROBlendConfig}


def _hiro(manager: str = "td3", level: dict | None = None, manager_over: dict | None = None, **top) -> HIROConfig:
    """The `manager` kind's HIRO config at test size: `TOP` and `top` on the hierarchy, `LEVEL` and
    `level` on the worker and on a learned manager (the DQN manager's net and rate: the critic's),
    then `manager_over` on the manager."""
    cls = CLASSES[manager]
    default = cls()
    lv = {**LEVEL, **(level or {})}
    m = default.manager
    if isinstance(m, TD3ManagerConfig):
        m = dataclasses.replace(m, **lv)
    elif isinstance(m, DQNManagerConfig):
        m = dataclasses.replace(m, learning_starts=lv["learning_starts"], batch_size=lv["batch_size"],
                                buffer_size=lv["buffer_size"], updates_per_step=lv["updates_per_step"],
                                hidden=lv["critic_hidden"], lr=lv["critic_lr"])
    m = dataclasses.replace(m, **(manager_over or {}))
    return cls(**{**TOP, **top}, worker=dataclasses.replace(default.worker, **lv), manager=m)


def test_goal_transition_and_intrinsic_reward_by_hand():
    s = jnp.array([1.0, 2.0, 0.3, 7.0])
    g = jnp.array([0.5, -1.0])
    s2 = jnp.array([1.2, 1.5, 0.9, 8.0])
    # h = s + g - s' on dims (0, 1): (1 + .5 - 1.2, 2 - 1 - 1.5)
    np.testing.assert_allclose(goal_transition(s, g, s2, (0, 1)), [0.3, -0.5], atol=1e-6)
    np.testing.assert_allclose(intrinsic_reward(s, g, s2, (0, 1)), -np.hypot(0.3, 0.5), atol=1e-6)
    # on other dims the same algebra applies
    np.testing.assert_allclose(goal_transition(s, g, s2, (2, 3)), [0.3 + 0.5 - 0.9, 7 - 1 - 8], atol=1e-6)
    # reaching the target exactly gives reward 0 and the zero goal
    np.testing.assert_allclose(intrinsic_reward(s, g, s.at[:2].add(g), (0, 1)), 0.0, atol=1e-6)


def test_goal_normalisation_round_trip():
    b = Bounds(low=[-1.5, -2.5], high=[3.5, 2.5])
    a = jnp.array([[-1.0, 1.0], [0.0, 0.5]])
    np.testing.assert_allclose(to_goal(a, b), [[-1.5, 2.5], [1.0, 1.25]], atol=1e-6)
    np.testing.assert_allclose(from_goal(to_goal(a, b), b), a, atol=1e-6)


def _policy(obs, goal):
    """A worker that steps a tenth of the way towards its goal: μ(s, g) = clip(g / 10, ±1)."""
    return jnp.clip(goal / 10.0, -1.0, 1.0)


def test_correction_scores_match_a_python_loop():
    rng = np.random.default_rng(0)
    c, K = 4, 5
    obs = rng.normal(size=(c, 3)).astype(np.float32)
    act = rng.uniform(-1, 1, size=(c, 2)).astype(np.float32)
    mask = np.array([1, 1, 1, 0], np.float32)
    cands = rng.normal(size=(K, 2)).astype(np.float32)
    got = correction_scores(jnp.asarray(cands), jnp.asarray(obs), jnp.asarray(act), jnp.asarray(mask),
                            _policy, (0, 2))
    want = []
    for g in cands:
        goal, score = g.copy(), 0.0
        for i in range(c):
            if i > 0:
                goal = obs[i - 1, [0, 2]] + goal - obs[i, [0, 2]]   # h, step by step
            if mask[i]:
                score -= np.sum((act[i] - np.clip(goal / 10.0, -1, 1)) ** 2)
        want.append(score)
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)


def test_correction_picks_the_goal_that_explains_the_actions():
    # The worker followed the goal g* = (4, -3) (its stored actions are μ(s_i, h^i(g*))); the
    # stored goal is wrong. The achieved delta equals g* only if the worker got there, so put g*
    # in as the achieved delta and check it wins over the stored goal and the samples.
    c = 5
    g_star = np.array([4.0, -3.0], np.float32)
    pos = np.cumsum(np.full((c, 2), 0.1, np.float32), axis=0) - 0.1          # s_0 … s_{c-1}
    obs = np.concatenate([pos, np.zeros((c, 1), np.float32)], axis=1)
    acts = np.stack([np.clip((pos[0] + g_star - pos[i]) / 10.0, -1, 1) for i in range(c)])
    bounds = Bounds(low=[-5.0, -5.0], high=[5.0, 5.0])
    end = np.concatenate([pos[0] + g_star, [0.0]]).astype(np.float32)           # achieved delta = g*
    stored = jnp.array([-2.0, 2.0])
    best = relabel(stored, jnp.asarray(obs), jnp.asarray(acts), jnp.ones(c), jnp.asarray(end), _policy, bounds,
                   (0, 1), jax.random.PRNGKey(0))
    np.testing.assert_allclose(best, g_star, atol=1e-5)
    # and when the stored goal is the true one, it is kept
    acts2 = np.stack([np.clip((pos[0] + np.array([-2.0, 2.0]) - pos[i]) / 10.0, -1, 1) for i in range(c)])
    kept = relabel(stored, jnp.asarray(obs), jnp.asarray(acts2), jnp.ones(c), jnp.asarray(end), _policy, bounds,
                   (0, 1), jax.random.PRNGKey(1))
    np.testing.assert_allclose(kept, stored, atol=1e-5)


def test_candidates_are_ten_and_clipped():
    bounds = Bounds(low=[-1.0, -1.0], high=[1.0, 1.0])
    cands = candidate_goals(jnp.array([[0.2, 0.3]]), jnp.array([[5.0, -5.0]]), bounds, jax.random.PRNGKey(0))
    assert cands.shape == (1, 10, 2)
    np.testing.assert_allclose(cands[0, 0], [0.2, 0.3])
    np.testing.assert_allclose(cands[0, 1], [1.0, -1.0])  # the achieved delta, clipped
    assert bool(jnp.all(bounds.contains(cands)))


def test_random_manager_goals_stay_in_range():
    hier = hrljax.make("point_push").hierarchy
    m = make_random_manager(hier)
    goals = jax.jit(lambda k: m.propose(m.init(k), jnp.zeros((4096, 4)), k, jnp.int32(0)))(jax.random.PRNGKey(0))
    assert goals.shape == (4096, 2)
    assert bool(jnp.all(hier.goal_bounds.contains(goals, atol=0.0)))
    # it covers the range, not a corner of it
    np.testing.assert_allclose(goals.min(0), hier.goal_bounds.low, atol=0.05)
    np.testing.assert_allclose(goals.max(0), hier.goal_bounds.high, atol=0.05)


def test_dqn_manager_goals_are_the_121_grid_vertices():
    hier = hrljax.make("point_maze").hierarchy
    goals = grid_goals(hier, 11)
    assert goals.shape == (121, 2)
    xs = np.linspace(-1.5, 3.5, 11)
    want = np.array([(x, y) for x in xs for y in xs])
    np.testing.assert_allclose(goals, want, atol=1e-6)
    # and the manager only ever proposes them
    env = hrljax.make("point_maze")
    m = hiro_managers.make_dqn_manager(_hiro("dqn"), env, hier)
    ms = m.init(jax.random.PRNGKey(0))
    proposed = m.propose(ms, jax.random.normal(jax.random.PRNGKey(1), (64, 4)), jax.random.PRNGKey(2), jnp.int32(0))
    dist = np.min(np.abs(np.asarray(proposed)[:, None, :] - goals[None]).sum(-1), axis=1)
    assert np.all(dist < 1e-6)


def test_frozen_worker_stops_changing():
    # A threshold every return exceeds: the worker freezes once 100 episodes have finished.
    cfg = _hiro(freeze_worker_at=-1e9, total_steps=12_000, level={"learning_starts": 800})
    trainer = make_train(cfg, hrljax.make("probe_goal"))
    chunk = jax.jit(trainer.chunk)
    hs = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    hs, _ = chunk(hs)   # 4000 steps / 30 = 133 episodes > 100: frozen by the end
    assert float(hs.worker.frozen) == 1.0
    worker_before, manager_before = hs.worker.learner, hs.manager.learner
    hs, metrics = chunk(hs)
    for a, b in zip(jax.tree.leaves(worker_before), jax.tree.leaves(hs.worker.learner)):
        np.testing.assert_array_equal(a, b)
    changed = [not np.array_equal(a, b) for a, b in zip(jax.tree.leaves(manager_before.actor),
                                                          jax.tree.leaves(hs.manager.learner.actor))]
    assert any(changed)  # the manager still learns
    assert float(metrics["worker_frozen"]) == 1.0


def test_scan_rollout_equals_python_loop():
    env = hrljax.make("probe_goal")
    cfg = _hiro("random")
    hier = env.hierarchy
    worker = hiro.make_hiro_worker(cfg, env, hier)
    manager = make_random_manager(hier)
    B, c = 4, 5
    stack = wrap(env, batch_size=B, episode_length=3)  # every episode ends (and resets) inside the segment
    hs = HierarchyState(manager=manager.init(jax.random.PRNGKey(0)), worker=worker.init(jax.random.PRNGKey(1)),
                        env_state=stack.reset(jax.random.PRNGKey(2)), goal=jnp.zeros((B, 2)),
                        episodes=EpisodeStats.create(B), key=jax.random.PRNGKey(3), steps=jnp.int32(0))
    segment = make_segment(manager, worker, stack, c, learn=False)
    scanned, (_, seg) = jax.jit(segment)(hs)

    # The same segment, one Python step at a time.
    key, k_goal, _, k_inner = jax.random.split(hs.key, 4)
    state = hs.env_state
    goal = manager.act(hs.manager, state.obs, k_goal)
    goal0, reward, alive = goal, np.zeros(B), np.ones(B)
    end_obs = np.zeros((B, 4))
    for k in jax.random.split(k_inner, c):
        _, _, k_new = jax.random.split(k, 3)
        obs = state.obs
        action = worker.act(hs.worker, obs, goal)
        state = stack.step(state, worker.env_action(action))
        final = state.info["final_obs"]
        goal = goal_transition(obs, goal, final, hier.goal_dims)
        fresh = manager.act(hs.manager, state.obs, k_new)
        goal = jnp.where(state.done[:, None] > 0, fresh, goal)
        reward += alive * np.asarray(state.reward)
        ending = alive * np.asarray(state.done) > 0
        end_obs[ending] = np.asarray(final)[ending]
        alive *= 1.0 - np.asarray(state.done)
    np.testing.assert_allclose(seg.goal, goal0, atol=1e-6)
    np.testing.assert_allclose(scanned.env_state.obs, state.obs, atol=1e-5)
    np.testing.assert_allclose(scanned.goal, goal, atol=1e-5)
    np.testing.assert_allclose(seg.reward, reward, atol=1e-5)
    np.testing.assert_allclose(seg.done, 1.0 - alive)
    np.testing.assert_array_equal(seg.done, np.ones(B))
    np.testing.assert_array_equal(seg.mask.sum(1), 3 * np.ones(B))  # the segment stops at the episode end
    np.testing.assert_allclose(seg.next_obs, end_obs, atol=1e-5)  # the true last obs of the episode


def _greedy_on_one(levels, hs, env):
    """`greedy_policy` of the single-seed state `hs`, as episode_metrics takes it."""
    from hrljax.agents.hrl.rollout import greedy_policy

    return greedy_policy(levels, env.observation_size, int(hs.goal.shape[-1])).given(hs)


@pytest.fixture(scope="module")
def trained():
    """Mean returns of HIRO's TD3 and random managers after 80k steps on `probe_goal`, by the
    hierarchy's own evaluation and (TD3) by per-step episodes of `greedy_policy`."""
    from hrljax.eval.episodes import episode_metrics

    env = hrljax.make("probe_goal")
    out = {}
    for manager in ("td3", "random"):
        trainer = make_train(_hiro(manager, total_steps=80_000), env)
        hs, _ = jax.jit(trainer.train)(jax.random.PRNGKey(0))
        out[manager] = float(jnp.mean(jax.jit(trainer.evaluate, static_argnums=2)(hs, jax.random.PRNGKey(7), 64).returns))
        if manager == "td3":
            policy = _greedy_on_one(trainer.levels, hs, env)
            sums = jax.jit(lambda k: episode_metrics(env, policy, k, 64))(jax.random.PRNGKey(8))
            out["td3 per step"] = float(jnp.mean(sums["return"]))
    return out


def test_hiro_learns_to_use_its_goals(trained):
    # The worker sees only its position and goal; the target is visible to the manager alone.
    # Moving at random or towards random goals scores about -33 over 30 steps; HIRO that sets
    # goals towards the target and follows them scores above -8 (its optimum is about -3).
    assert trained["random"] < -20.0
    assert trained["td3"] > -8.0, trained
    # the per-step greedy policy is the same hierarchy (other episodes: other targets)
    assert trained["td3 per step"] > -8.0 and abs(trained["td3 per step"] - trained["td3"]) < 1.5, trained


def test_the_per_step_greedy_policy_decides_every_c_steps_and_carries_the_goal_by_h():
    """`greedy_policy` through `episode_metrics` against a Python loop of the same
    rule: the manager at steps 0, c, 2c, …, h in between (12 steps, c = 5: a last short segment)."""
    from hrljax.eval.episodes import episode_metrics

    env = hrljax.make("probe_goal", episode_length=12)
    trainer = make_train(_hiro("td3", total_steps=4_000), env)  # untrained: any goals
    hs = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    manager, worker, c = trainer.levels
    assert c == 5
    record = lambda state, action, nxt: {"obs": state.obs, "action": action}  # noqa: E731
    key = jax.random.PRNGKey(4)
    out = jax.jit(lambda k: episode_metrics(env, _greedy_on_one(trainer.levels, hs, env), k, 1, record=record))(key)
    k_reset, k_act = jax.random.split(jax.random.split(key, 1)[0])
    state = env.reset(k_reset)
    obs_seen, actions, goal = [], [], None
    for t in range(12):
        obs = state.obs
        if t % c == 0:
            goal = manager.act(hs.manager, obs[None], jax.random.fold_in(k_act, t))[0]
        action = worker.env_action(worker.act(hs.worker, obs[None], goal[None]))[0]
        obs_seen.append(obs)
        actions.append(action)
        state = env.step(state, action)
        goal = goal_transition(obs, goal, state.obs, env.hierarchy.goal_dims)
    np.testing.assert_allclose(out["trace"]["obs"][0], np.stack(obs_seen), atol=1e-5)
    np.testing.assert_allclose(out["trace"]["action"][0], np.stack(actions), atol=1e-5)
    assert len({tuple(np.round(a, 4)) for a in np.asarray(actions)}) > 2  # the goals (and so the actions) moved


@pytest.mark.parametrize("manager", ["td3", "dqn", "pheromone", "blend"])
def test_every_manager_trains_a_chunk_and_without_a_threshold_the_worker_never_freezes(manager):
    # the learned managers also run with scaled network inputs (the raw path: the learning test)
    trainer = make_train(_hiro(manager, total_steps=4_000, scale_inputs=manager in ("td3", "dqn"),
                               level={"learning_starts": 800}),
                         hrljax.make("probe_goal"))
    hs, metrics = jax.jit(trainer.chunk)(jax.jit(trainer.init)(jax.random.PRNGKey(0)))
    assert int(hs.steps) == 4_000
    assert np.isfinite(float(metrics["episode_return"]))
    assert np.isfinite(float(metrics["worker_critic_loss"]))
    assert float(hs.worker.frozen) == 0.0 and float(metrics["worker_frozen"]) == 0.0  # 133 episodes, no threshold


def test_scaled_inputs_map_the_declared_box_to_the_unit_box():
    env = hrljax.make("point_push")
    b = env.observation_bounds
    low, high = np.asarray(b.low, np.float32), np.asarray(b.high, np.float32)
    seen = levels.net_input(env, None, True)
    np.testing.assert_allclose(seen(jnp.stack([low, high, (low + high) / 2])),
                               [[-1.0] * 4, [1.0] * 4, [0.0] * 4], atol=1e-6)
    # a view keeps its own dimensions' scaling: t/10 = 25 is the middle of [0, 50]
    obs = jnp.asarray([0.0, 0.0, 0.0, 25.0])
    np.testing.assert_allclose(levels.net_input(env, (3,), True)(obs), [(25.0 - (low[3] + high[3]) / 2) * 2 / (high[3] - low[3])],
                               atol=1e-6)
    np.testing.assert_array_equal(levels.net_input(env, (0, 3), False)(obs), [0.0, 25.0])

    class Unbounded:
        name = "unbounded"
        observation_bounds = Bounds(low=np.array([-np.inf], np.float32), high=np.array([1.0], np.float32))

    with pytest.raises(ValueError, match="unbounded"):
        levels.net_input(Unbounded(), None, True)


def test_exploration_std_is_constant_or_decays_linearly_after_the_first_update():
    std = levels.exploration_std
    assert float(std(HIROConfig().worker, jnp.int32(10**6), 10**7)) == pytest.approx(0.1)
    level = TD3LearnerConfig(learning_starts=100, exploration_noise=0.2, exploration_decay_steps=1_000,
                             exploration_noise_final=0.05)
    got = [float(std(level, jnp.int32(s), 10**7)) for s in (0, 100, 600, 1_100, 5_000)]
    np.testing.assert_allclose(got, [0.2, 0.2, 0.125, 0.05, 0.05], rtol=1e-6)
    # no decay length: over the rest of the run (here 2100 steps after learning_starts)
    rest = dataclasses.replace(level, exploration_decay_steps=None)
    np.testing.assert_allclose(float(std(rest, jnp.int32(1_150), 2_200)), 0.125, rtol=1e-6)
    with pytest.raises(ValueError, match="exploration_decay_steps"):
        TD3LearnerConfig(exploration_decay_steps=-1)


def test_bad_configs_name_the_field():
    with pytest.raises(ValueError, match="HIROConfig.manager"):
        HIROConfig(manager="oracle")
    with pytest.raises(ValueError, match="HIROConfig.manager=.*TD3ManagerConfig"):
        HIROConfig(manager=DQNManagerConfig())  # the DQN manager is hiro_dqn's
    with pytest.raises(ValueError, match="HIROConfig.worker.noise"):
        HIROConfig(worker=dataclasses.replace(HIROConfig().worker, noise="ou"))
    with pytest.raises(ValueError, match="HIRODQNConfig.worker"):
        HIRODQNConfig(worker=TD3ManagerConfig(normalise_obs=True))
    with pytest.raises(ValueError, match="chunk_steps"):
        HIROConfig(num_envs=16, segment_steps=10, chunk_steps=1000)
    with pytest.raises(ValueError, match="hierarchy"):
        make_train(_hiro(), hrljax.make("mountain_car_continuous"))
    with pytest.raises(ValueError, match="continuous"):
        make_train(_hiro(), hrljax.make("mountain_car"))


def test_point_envs_declare_the_dissertation_goal_ranges():
    want = {"point_maze": ([-1.5, -1.5], [3.5, 3.5]), "point_push": ([-2.5, -1.5], [2.5, 3.5]),
            "point_fall": ([-1.5, -1.5], [2.5, 4.5])}
    for name, (low, high) in want.items():
        h: Hierarchy = hrljax.make(name).hierarchy
        assert h.goal_dims == (0, 1)
        np.testing.assert_allclose(h.goal_bounds.low, low)
        np.testing.assert_allclose(h.goal_bounds.high, high)


@pytest.mark.parametrize("manager", ["td3", "dqn"])
def test_each_level_buffer_holds_its_own_buffer_size_transitions(manager):
    env = hrljax.make("probe_goal")

    def capacities(**over):
        shapes = jax.eval_shape(make_train(_hiro(manager, manager_over=over), env).init,
                                jax.random.PRNGKey(0))
        return ({x.shape[0] for x in jax.tree.leaves(shapes.manager.buffer.data)},
                {x.shape[0] for x in jax.tree.leaves(shapes.worker.buffer.data)})

    assert capacities() == ({20_000}, {20_000})
    assert capacities(buffer_size=300) == ({300}, {20_000})
    with pytest.raises(ValueError, match="buffer_size"):
        CLASSES[manager]().manager.__class__(buffer_size=0)
