"""The Panda (the Panda study): kinematics against the DH table, limits, d_min, the carried-over obstacle,
the reward terms and success counting, and the hybrid switch.

One jitted single-env `reset` / `step` pair of `panda_reach_avoid` serves every test here
(scenes are chosen through the sweepable params, which never recompile).
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

import hrljax
from hrljax.agents.hrl.hybrid import hybrid_action, hybrid_policy, switch
from hrljax.agents.hrl.select import FrozenWorker
from hrljax.envs import wrap
from hrljax.envs.panda import PandaConfig, scenario_params
from hrljax.envs.panda import build_xml as X
from hrljax.envs.panda.panda import TARGET_CLEARANCE
from tests.envs import check_sibling, stepwise

FAR = (5.0, 5.0, 5.0)
FINGERS = X.CAPSULES[-1]
"""The fingers' capsule: across the hand frame's y at the fingertips."""
AXIS_ABOVE_TCP = X.TCP_OFFSET - FINGERS[1][2]
"""How far its axis lies above the TCP when the hand points down (the ready pose) [m]."""
BOTTOM_BELOW_TCP = FINGERS[3] - AXIS_ABOVE_TCP
"""How far the hand's lowest point lies below the TCP when it points down [m]."""


@functools.cache
def _env():
    return hrljax.make("panda_reach_avoid")


@functools.cache
def _programs():
    env = _env()
    return jax.jit(env.reset), jax.jit(env.step)


@pytest.mark.slow
def test_panda_reach_avoid_meets_the_sibling_contract():
    # the registry contract of this sibling (tests/envs/__init__.py), on this file's programs
    env, (reset, step) = _env(), _programs()
    check_sibling("panda_reach_avoid", env, stepwise(lambda key: reset(key, env.default_params()), step))


def _scene(target, obstacle, speed=0.0, end=None):
    """Fixed-scenario params: target, obstacle start (and end) [m], speed [m/s]."""
    return scenario_params(0).replace(target=jnp.asarray(target, jnp.float32),
                                      obstacle_start=jnp.asarray(obstacle, jnp.float32),
                                      obstacle_end=jnp.asarray(obstacle if end is None else end, jnp.float32),
                                      obstacle_speed=jnp.float32(speed))


def _ready_tcp() -> np.ndarray:
    """The end-effector's position [m] in the ready pose (MuJoCo C, float64)."""
    m = mujoco.MjModel.from_xml_path(str(X.XML_PATH))
    d = mujoco.MjData(m)
    d.qpos[:] = X.READY
    mujoco.mj_kinematics(m, d)
    return d.site("ee").xpos.copy()


def _dh_frames(q):
    """World transforms [7, 4, 4] of the DH frames 1–7 (Craig's convention, docs/studies/panda.md)."""
    T, out = np.eye(4), []
    for (a, d, alpha), theta in zip(X.DH, q):
        ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
        T = T @ np.array([[ct, -st, 0, a], [st * ca, ct * ca, -sa, -d * sa], [st * sa, ct * sa, ca, d * ca],
                          [0, 0, 0, 1]])
        out.append(T)
    return np.stack(out)


def test_xml_is_generated_from_build_xml():
    assert X.XML_PATH.read_text() == X.build(), "envs_xml/panda/panda.xml is stale: run `make xml`"


def test_forward_kinematics_match_the_dh_table():
    m = mujoco.MjModel.from_xml_path(str(X.XML_PATH))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    configs = [np.zeros(7), np.array(X.READY)] + [np.array([rng.uniform(*r) for r in X.JOINT_LIMITS])
                                                   for _ in range(6)]
    for q in configs:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        frames = _dh_frames(q)
        for i in range(7):
            b = m.body(f"link{i + 1}").id
            np.testing.assert_allclose(d.xpos[b], frames[i][:3, 3], atol=1e-6)
            np.testing.assert_allclose(d.xmat[b].reshape(3, 3), frames[i][:3, :3], atol=1e-6)
        flange = frames[6] @ np.array([0, 0, X.FLANGE_D, 1.0])
        tcp = frames[6] @ np.array([0, 0, X.FLANGE_D + X.TCP_OFFSET, 1.0])
        np.testing.assert_allclose(d.xpos[m.body("hand").id], flange[:3], atol=1e-6)
        np.testing.assert_allclose(d.site("ee").xpos, tcp[:3], atol=1e-6)


def test_model_declares_the_published_limits():
    m = mujoco.MjModel.from_xml_path(str(X.XML_PATH))
    np.testing.assert_allclose(m.jnt_range, X.JOINT_LIMITS)
    np.testing.assert_allclose(m.actuator_ctrlrange[:, 1], X.VELOCITY_LIMITS)
    assert m.opt.timestep * PandaConfig().n_frames == pytest.approx(0.05)


def test_observation_sizes():
    assert hrljax.make("panda_reach_avoid").observation_size == 20
    assert hrljax.make("panda_avoid").observation_size == 20
    assert hrljax.make("panda_reach").observation_size == 17
    assert _env().action_size == 7


def test_velocity_and_joint_limits_are_enforced():
    env = _env()
    reset, step = _programs()
    state = reset(jax.random.PRNGKey(0), _scene((0.5, 0.0, 0.3), FAR))
    rng = np.random.default_rng(1)
    vmax = np.array(X.VELOCITY_LIMITS)
    lo, hi = np.array(X.JOINT_LIMITS).T
    saw_fast = False
    for t in range(60):
        if t % 6 == 0:  # far beyond [-1, 1], held for several steps so that joints run into their ranges
            action = jnp.asarray(np.sign(rng.normal(size=7)) * 5.0, jnp.float32)
        state = step(state, action)
        qvel, qpos = np.asarray(state.data.qvel), np.asarray(state.data.qpos)
        # the servo tracks its clipped command; the links' coupling adds at most ~0.1 % (measured)
        assert np.all(np.abs(qvel) <= vmax * 1.005), f"step {t}: |qvel| {np.abs(qvel)} above limits {vmax}"
        assert np.all(qpos >= lo - 1e-3) and np.all(qpos <= hi + 1e-3), f"step {t}: qpos {qpos} out of range"
        saw_fast |= bool(np.any(np.abs(qvel) > 0.99 * vmax))
    assert saw_fast, "no joint ever reached its speed limit: the check above proved nothing"
    assert env.observation_bounds.contains(state.obs)


def test_d_min_against_a_hand_computed_case():
    """Box straight below the fingertips at the ready pose: the fingers' capsule (horizontal,
    its axis 3.4 mm above the TCP, radius 2 cm) is the nearest part, `gap − 1.66 cm` from the box top."""
    env = _env()
    reset, _ = _programs()
    tcp = _ready_tcp()
    gap = 0.12
    box = tcp - np.array([0.0, 0.0, gap + X.OBSTACLE_HALF[2]])
    state = reset(jax.random.PRNGKey(0), _scene((0.5, 0.0, 0.3), box))
    assert BOTTOM_BELOW_TCP == pytest.approx(0.0166, abs=1e-9)
    assert float(state.info["d_min"]) == pytest.approx(gap - BOTTOM_BELOW_TCP, abs=1e-5)
    # and against brute force over every capsule (dense points along each axis)
    a, b = (np.asarray(x) for x in jax.jit(env.capsules)(state.data))
    t = np.linspace(0, 1, 20001)[:, None, None]
    pts = a[None] + t * (b - a)[None]
    q = np.abs(pts - box) - np.array(X.OBSTACLE_HALF)
    dist = np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(-1), 0) - np.array([c[3] for c in X.CAPSULES])
    assert float(state.info["d_min"]) == pytest.approx(dist.min(), abs=1e-4)


@pytest.mark.slow
def test_obstacle_moves_carries_over_across_auto_resets_and_keeps_clear_of_the_target():
    """Also: every state's data holds the kinematics of its own qpos, across auto-resets too."""
    env = _env()
    wrapped = wrap(env, episode_length=3)
    reset, step = jax.jit(wrapped.reset), jax.jit(wrapped.step)
    kinematics = jax.jit(lambda d: mjx.kinematics(env.mjx_model, d))
    state = reset(jax.random.PRNGKey(4))
    positions, targets, dones = [np.asarray(state.info["obstacle"])], [np.asarray(state.info["target"])], []
    speeds = [float(state.info["obstacle_speed"])]
    for _ in range(30):
        state = step(state, jnp.zeros(7))
        positions.append(np.asarray(state.info["obstacle"]))
        targets.append(np.asarray(state.info["target"]))
        speeds.append(float(state.info["obstacle_speed"]))
        dones.append(float(state.done))
        np.testing.assert_allclose(np.asarray(state.data.mocap_pos[env._m_obstacle]), positions[-1], atol=1e-6)
        # the next step's first substep reuses these kinematics (physics_step's kinematics_done)
        np.testing.assert_allclose(np.asarray(state.data.xpos), np.asarray(kinematics(state.data).xpos), atol=1e-6)
    assert dones[2] == 1.0 and dones[5] == 1.0  # auto-resets happened
    # every target, the first and each redrawn one, keeps clear of the obstacle, which never closes in
    gaps = np.linalg.norm(np.stack(positions)[:, :2] - np.stack(targets)[:, :2], axis=-1)
    assert np.all(gaps >= TARGET_CLEARANCE - 1e-6), gaps
    steps = np.linalg.norm(np.diff(np.stack(positions), axis=0), axis=-1)
    assert np.all(steps <= 0.04 * env.dt + 1e-6), f"the obstacle jumped: {steps}"
    assert np.sum(steps > 1e-5) >= 10, f"the obstacle hardly moved: {steps}"
    assert not np.allclose(targets[3], targets[2]), "the target should be redrawn at a reset"
    # a bare reset from scratch would put it elsewhere
    fresh = _programs()[0](jax.random.PRNGKey(5), env.default_params())
    assert np.linalg.norm(np.asarray(fresh.info["obstacle"]) - positions[3]) > 0.01


def test_blocked_share_puts_the_target_behind_the_obstacle():
    """`blocked_share = 1`: every target is still clear of the obstacle, and the obstacle stands
    nearer the line from the ready pose's end-effector to it than with the default pick (same keys,
    so the same candidates and obstacle); the default config never does."""
    from hrljax.envs.geometry import point_segment_distance

    keys = jax.random.split(jax.random.PRNGKey(3), 512)
    scenes = {}
    for share in (0.0, 1.0):
        env = hrljax.make("panda_reach_avoid", blocked_share=share)
        s = jax.jit(jax.vmap(env.reset))(keys)
        scenes[share] = (np.asarray(s.info["target"]), np.asarray(s.info["obstacle"]), np.asarray(s.info["blocked"]))
    ee = _ready_tcp()[:2]
    off_path = {k: np.asarray(point_segment_distance(o[:, :2], np.broadcast_to(ee, t[:, :2].shape), t[:, :2]))
                for k, (t, o, _) in scenes.items()}
    (_, o0, b0), (t1, o1, b1) = scenes[0.0], scenes[1.0]
    np.testing.assert_array_equal(o0, o1)
    assert not b0.any() and b1.all()
    assert np.all(np.linalg.norm(t1[:, :2] - o1[:, :2], axis=-1) >= TARGET_CLEARANCE - 1e-6)
    assert np.all(off_path[1.0] <= off_path[0.0] + 1e-6)
    # measured on these keys: mean 0.33 → 0.20 m; within 10 cm of the path 6 % → 12 % of the scenes
    # (an obstacle outside the target region's shadow, e.g. at y = ±0.6, cannot be put in the way)
    assert np.mean(off_path[1.0]) < 0.75 * np.mean(off_path[0.0]), (off_path[1.0].mean(), off_path[0.0].mean())
    assert np.sum(off_path[1.0] < 0.1) >= 1.5 * np.sum(off_path[0.0] < 0.1)


def test_fixed_scenario_obstacle_shuttles_between_its_ends():
    reset, step = _programs()
    start, end = np.array([0.4, -0.2, 0.3]), np.array([0.4, -0.19, 0.3])  # 1 cm apart
    state = reset(jax.random.PRNGKey(0), _scene((0.5, 0.0, 0.3), start, speed=0.04, end=end))
    ys = []
    for _ in range(12):  # 2 mm per step: 5 steps out, 5 back
        state = step(state, jnp.zeros(7))
        ys.append(float(state.info["obstacle"][1]))
    assert max(ys) == pytest.approx(-0.19, abs=1e-6)
    assert ys[-1] < -0.19 + 1e-6 and ys[-1] < ys[5]


def test_success_counting_and_reward_terms_on_scripted_episodes():
    env = _env()
    cfg = env.config
    reset, step = _programs()
    tcp = _ready_tcp()
    # the arm holds still with its TCP 1 cm from the target and the obstacle far away
    state = reset(jax.random.PRNGKey(0), _scene(tcp + [0.01, 0, 0], FAR))
    rewards, successes = [], []
    for _ in range(cfg.success_steps + 5):
        state = step(state, jnp.zeros(7))
        rewards.append(float(state.reward))
        successes.append(float(state.metrics["success"]))
        assert float(state.metrics["r_o"]) == 0.0
        assert float(state.done) == 0.0  # training: the episode runs on past its success
    np.testing.assert_allclose(rewards, cfg.p_s - 0.01, atol=1e-4)  # R_t + R_s
    assert successes.index(1.0) == cfg.success_steps - 1 and sum(successes) == 1.0
    # the same, with the obstacle within tau_o of the arm: R_o instead of R_s, no success
    # the box top 0.8 tau_o under the hand's lowest point
    box = tcp - np.array([0.0, 0.0, BOTTOM_BELOW_TCP + 0.8 * cfg.tau_o + X.OBSTACLE_HALF[2]])
    state = reset(jax.random.PRNGKey(0), _scene(tcp + [0.01, 0, 0], box))
    collisions = []
    for _ in range(cfg.success_steps + 5):
        state = step(state, jnp.zeros(7))
        assert float(state.metrics["r_o"]) == -cfg.p_o and float(state.metrics["r_s"]) == 0.0
        assert float(state.metrics["success"]) == 0.0
        collisions.append(float(state.metrics["collision"]))
    assert collisions[0] == 1.0 and sum(collisions) == 1.0
    # target out of reach of tau_s: only R_t
    state = step(reset(jax.random.PRNGKey(0), _scene(tcp + [0.2, 0, 0], FAR)), jnp.zeros(7))
    assert float(state.reward) == pytest.approx(-0.2, abs=1e-4)


def test_reward_margin_penalises_inside_the_margin_and_counts_collisions_at_tau_o():
    """`reward_margin`: a box between τ_o and τ_o + margin from the arm costs R_o and withholds
    R_s, yet is no collision and the held target still succeeds; without the margin the same
    scene is the study's full success reward. The evaluation env turns the margin off."""
    from hrljax.envs.panda import evaluation_env

    margin = 0.05
    env = hrljax.make("panda_reach_avoid", reward_margin=margin)
    cfg = env.config
    tcp = _ready_tcp()
    # the box top τ_o + margin/2 under the hand's lowest point
    box = tcp - np.array([0.0, 0.0, BOTTOM_BELOW_TCP + cfg.tau_o + 0.5 * margin + X.OBSTACLE_HALF[2]])
    scene = _scene(tcp + [0.01, 0, 0], box)
    for e, penalised in ((env, True), (_env(), False)):
        step = jax.jit(e.step)
        state = jax.jit(e.reset)(jax.random.PRNGKey(0), scene)
        successes = []
        for _ in range(cfg.success_steps + 2):
            state = step(state, jnp.zeros(7))
            assert cfg.tau_o < float(state.metrics["d_min"]) < cfg.tau_o + margin
            assert float(state.metrics["collision"]) == 0.0 and float(state.metrics["colliding"]) == 0.0
            want_o, want_s = (-cfg.p_o, 0.0) if penalised else (0.0, cfg.p_s)
            assert float(state.metrics["r_o"]) == want_o and float(state.metrics["r_s"]) == want_s
            successes.append(float(state.metrics["success"]))
        assert sum(successes) == 1.0  # the success metric is the test's, margin or not
    assert evaluation_env(env).config.reward_margin == 0.0
    with pytest.raises(ValueError, match="reward_margin"):
        hrljax.make("panda_reach_avoid", reward_margin=-0.01)


def _constant_worker(name, value, obs_index):
    return FrozenWorker(name, lambda obs: jnp.full(7, value) + 0.0 * jnp.sum(obs), tuple(obs_index), tuple(range(7)))


def test_hybrid_switches_exactly_at_tau_hyb():
    tau_o, tau_s, tau_hyb = 0.1, 0.05, 0.2
    eps = 1e-6
    reach, avoid = _constant_worker("reach", 0.5, range(17)), _constant_worker("avoid", -0.5, range(20))
    obs = jnp.zeros(20)
    cases = [(tau_hyb - eps, 1.0, 1), (tau_hyb, 1.0, 2), (tau_hyb + eps, 1.0, 2), (tau_o - eps, 1.0, 0),
             (tau_o, 1.0, 1), (0.5, tau_s - eps, 0), (0.5, tau_s, 2)]
    for d_min, d_target, mode in cases:
        assert int(switch(jnp.float32(d_min), jnp.float32(d_target), tau_o, tau_s, tau_hyb)) == mode, (d_min, d_target)
        action, got = hybrid_action(obs, jnp.float32(d_min), jnp.float32(d_target), reach, avoid, tau_o, tau_s,
                                    tau_hyb)
        expected = {0: 0.0, 1: -0.5, 2: 0.5}[mode]
        np.testing.assert_allclose(np.asarray(action), expected)
        assert int(got) == mode


def test_hybrid_policy_rejects_bad_thresholds_and_workers():
    env = _env()
    workers = (_constant_worker("reach", 0.5, range(17)), _constant_worker("avoid", -0.5, range(20)))
    with pytest.raises(ValueError, match="tau_hyb"):
        hybrid_policy(env, workers, tau_hyb=0.5 * env.config.tau_o)
    with pytest.raises(ValueError, match="'reach' and 'avoid'"):
        hybrid_policy(env, workers[:1], tau_hyb=0.2)


def test_beside_share_puts_the_target_next_to_the_obstacle():
    """`beside_share = 1`: every target is still clear of the obstacle and is the clear candidate
    nearest it, so never farther from it than the default pick (same keys: the same candidates and
    obstacle); after an auto-reset's carry-over the rule still holds."""
    keys = jax.random.split(jax.random.PRNGKey(4), 512)
    scenes = {}
    for share in (0.0, 1.0):
        env = hrljax.make("panda_reach_avoid", beside_share=share)
        s = jax.jit(jax.vmap(env.reset))(keys)
        scenes[share] = s
    gap = {k: np.linalg.norm(np.asarray(s.info["target"])[:, :2] - np.asarray(s.info["obstacle"])[:, :2], axis=-1)
           for k, s in scenes.items()}
    s0, s1 = scenes[0.0], scenes[1.0]
    np.testing.assert_array_equal(np.asarray(s0.info["obstacle"]), np.asarray(s1.info["obstacle"]))
    assert not np.asarray(s0.info["beside"]).any() and np.asarray(s1.info["beside"]).all()
    assert not np.asarray(s1.info["blocked"]).any()
    assert np.all(gap[1.0] >= TARGET_CLEARANCE - 1e-6)
    assert np.all(gap[1.0] <= gap[0.0] + 1e-6) and np.mean(gap[1.0]) < np.mean(gap[0.0]) - 0.05
    draws, obstacle = np.asarray(s1.info["target_draws"]), np.asarray(s1.info["obstacle"])
    cand = np.linalg.norm(draws[:, :, :2] - obstacle[:, None, :2], axis=-1)
    nearest = np.min(np.where(cand >= TARGET_CLEARANCE, cand, np.inf), axis=1)
    np.testing.assert_allclose(gap[1.0], nearest, atol=1e-6)
    # the carried-over obstacle of an ending episode: the fresh target is re-picked beside it
    env = hrljax.make("panda_reach_avoid", beside_share=1.0)
    old, new = jax.tree.map(lambda x: x[0], s1), jax.tree.map(lambda x: x[1], s1)
    carried = jax.jit(env.carry_over)(old, new)
    o, t = np.asarray(carried.info["obstacle"]), np.asarray(carried.info["target"])
    cand = np.linalg.norm(np.asarray(new.info["target_draws"])[:, :2] - o[:2], axis=-1)
    np.testing.assert_allclose(np.linalg.norm(t[:2] - o[:2]), np.min(cand[cand >= TARGET_CLEARANCE]), atol=1e-6)


def test_evaluation_env_ends_the_episode_with_its_success():
    """The Panda study's test (Algorithm 4): the episode ends on the step it succeeds, so a collision
    after the success is never counted; the training knobs are off. Both envs are stepped by
    their own jitted reset/step (the training env's are this file's shared programs)."""
    from hrljax.envs.panda import evaluation_env

    env = evaluation_env(hrljax.make("panda_reach_avoid", beside_share=0.5))
    assert env.config.end_on_success and env.config.beside_share == 0.0 and env.config.blocked_share == 0.0
    tcp = _ready_tcp()
    # the arm holds still 1 cm from the target; the obstacle comes at it after the success
    box = tcp - np.array([0.0, 0.0, BOTTOM_BELOW_TCP + 0.5 * env.config.tau_o + X.OBSTACLE_HALF[2]])
    late = _scene(tcp + [0.01, 0, 0], box + [0.0, -0.25, 0.0], speed=0.04, end=box + [0.0, 0.1, 0.0])

    def held(reset, step, steps):
        """Per step until the episode ends or the first collision: (success, collision, done)."""
        state, out = reset(jax.random.PRNGKey(1), late), []
        for _ in range(steps):
            state = step(state, jnp.zeros(7))
            out.append(tuple(float(x) for x in (state.metrics["success"], state.metrics["collision"], state.done)))
            if out[-1][1] or out[-1][2]:
                break
        return np.array(out)

    tested = held(jax.jit(env.reset), jax.jit(env.step), env.episode_length)
    assert len(tested) == env.config.success_steps and tested[-1, 2] == 1.0 and not tested[:-1, 2].any()
    assert tested[-1, 0] == 1.0 and tested[:, 0].sum() == 1.0 and tested[:, 1].sum() == 0.0
    # the same scene in training: the episode runs on past the success, into the collision
    trained = held(*_programs(), _env().episode_length)
    assert trained[env.config.success_steps - 1, 0] == 1.0 and trained[:, 0].sum() == 1.0
    assert trained[-1, 1] == 1.0 and not trained[:, 2].any(), "the obstacle never reached the held arm"


def test_bad_config_is_rejected_by_name():
    with pytest.raises(ValueError, match="tau_o"):
        hrljax.make("panda_reach_avoid", tau_o=0.0)
    with pytest.raises(ValueError, match="success_steps"):
        hrljax.make("panda_reach", success_steps=0)
    with pytest.raises(ValueError, match="blocked_share"):
        hrljax.make("panda_reach_avoid", blocked_share=1.5)
    with pytest.raises(ValueError, match="beside_share"):
        hrljax.make("panda_reach_avoid", blocked_share=0.6, beside_share=0.6)
    with pytest.raises(ValueError, match="scenario 7"):
        scenario_params(7)
