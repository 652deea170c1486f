"""The control environments: PID tuning equals running the scenario under that PID, the PID as an
`acting.evaluate` policy, output adjustment and online tuning around the same PID, rewards, events."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hrljax
from hrljax.agents.common.acting import evaluate
from hrljax.control.pid import HAND_GAINS, PIDObservation, make_pid_policy
from hrljax.envs import wrap
from hrljax.envs.control import pid_config

CONTROL_ENVS = ("first_order", "second_order", "setpoint_change", "input_disturbance", "output_disturbance",
                "pid_tuning", "online_tuning", "output_adjustment")


def _python_pid_return(env, key, gains):
    """−Σ|e| of the scenario under the PID, stepped one call at a time with a float PID."""
    cfg = pid_config(env.config)
    kp, ki, kd = gains
    state = env.reset(key)
    integral, prev_e, total = 0.0, float(state.obs[2]), 0.0
    for _ in range(env.episode_length):
        e = float(state.obs[2])
        integral = min(max(integral + e * cfg.dt, -cfg.integral_limit), cfg.integral_limit)
        u = min(max(kp * e + ki * integral + kd * (e - prev_e) / cfg.dt, cfg.u_min), cfg.u_max)
        prev_e = e
        state = env.step(state, jnp.array([u], jnp.float32))
        total += float(state.reward)
    return total


def test_all_seven_scenarios_are_registered():
    assert set(CONTROL_ENVS) <= set(hrljax.registered())


def test_pid_tuning_with_hand_gains_returns_minus_sum_abs_error_of_the_scenario_under_that_pid():
    tuning, scenario = hrljax.make("pid_tuning"), hrljax.make("setpoint_change")
    key = jax.random.PRNGKey(3)
    state = tuning.reset(key)
    after = jax.jit(tuning.step)(state, jnp.array(HAND_GAINS))
    expected = _python_pid_return(scenario, key, HAND_GAINS)
    assert expected < -10.0  # a real setpoint step happened
    np.testing.assert_allclose(float(after.reward), expected, rtol=1e-4)
    np.testing.assert_allclose(float(after.obs[0]), -expected, rtol=1e-4)
    assert float(after.done) == 1.0


def test_pid_policy_through_evaluate_equals_pid_tuning_per_episode():
    scenario = hrljax.make("setpoint_change")
    wrapped = PIDObservation(scenario)
    policy = make_pid_policy(wrapped.pid)
    key = jax.random.PRNGKey(5)
    result = jax.jit(lambda k: evaluate(wrapped, policy, jnp.array(HAND_GAINS), k, 4))(key)
    tuning = hrljax.make("pid_tuning")
    keys = jax.random.split(key, 4)  # VmapWrapper's per-episode keys
    rewards = jax.vmap(lambda k: tuning.step(tuning.reset(k), jnp.array(HAND_GAINS)).reward)(keys)
    np.testing.assert_allclose(np.asarray(result.returns), np.asarray(rewards), rtol=1e-4)


def test_output_adjustment_with_zero_action_and_online_tuning_with_zero_change_are_the_pid():
    key = jax.random.PRNGKey(7)
    reference = hrljax.make("pid_tuning")
    expected = float(reference.step(reference.reset(key), jnp.array(HAND_GAINS)).reward)
    for name, overrides, action in (("output_adjustment", {}, jnp.zeros(1)),
                                    ("online_tuning", {"initial_gains": HAND_GAINS}, jnp.zeros(3))):
        env = hrljax.make(name, **overrides)

        def run(k):
            def body(s, _):
                s = env.step(s, action)
                return s, s.reward
            return jnp.sum(jax.lax.scan(body, env.reset(k), None, length=env.episode_length)[1])

        np.testing.assert_allclose(float(jax.jit(run)(key)), expected, rtol=1e-4, err_msg=name)


def test_online_tuning_moves_and_clips_the_gains():
    env = hrljax.make("online_tuning")
    s = env.step(env.reset(jax.random.PRNGKey(0)), jnp.array([7.0, -1.0, 2.0]))
    np.testing.assert_allclose(np.asarray(s.obs[:3]), [5.0, 0.0, 2.0])
    s = env.step(s, jnp.array([5.0, 5.0, 5.0]))
    np.testing.assert_allclose(np.asarray(s.obs[:3]), [10.0, 5.0, 7.0])


def test_squared_du_reward_is_eq_4_1():
    env = hrljax.make("second_order", reward="squared_du")
    s0 = env.reset(jax.random.PRNGKey(0))
    s1 = env.step(s0, jnp.array([4.0]))
    s2 = env.step(s1, jnp.array([-2.0]))
    e = float(s2.metrics["error"])
    np.testing.assert_allclose(float(s2.reward), -(e**2) - 0.01 * 36.0, rtol=1e-5)
    np.testing.assert_allclose(float(s1.reward), -float(s1.metrics["error"]) ** 2 - 0.01 * 16.0, rtol=1e-5)


@pytest.mark.parametrize("name", ["setpoint_change", "input_disturbance", "output_disturbance"])
def test_events_are_drawn_from_the_reset_key_inside_their_ranges(name):
    env = hrljax.make(name)
    data = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), 64)).data
    size = np.asarray(data.sp_after if name == "setpoint_change" else data.disturbance)
    low, high = (2.0, 10.0) if name == "setpoint_change" else (1.0, 5.0)
    assert np.all((np.abs(size) >= low) & (np.abs(size) <= high)) and np.any(size > 0) and np.any(size < 0)
    steps = np.asarray(data.sp_step if name == "setpoint_change" else data.dist_step)
    assert steps.min() >= 10 and steps.max() <= 100 and len(np.unique(steps)) > 10
    assert len(np.unique(size)) == 64


def test_disturbances_act_where_they_should():
    key = jax.random.PRNGKey(1)
    for name in ("input_disturbance", "output_disturbance"):
        env = hrljax.make(name)
        s = env.reset(key)
        ys = []
        for _ in range(int(s.data.dist_step) + 3):
            s = env.step(s, jnp.zeros(1))
            ys.append(float(s.metrics["y"]))
        assert np.all(np.array(ys[: int(s.data.dist_step) - 1]) == 0.0)
        if name == "output_disturbance":  # the measurement jumps by the disturbance at once
            assert abs(ys[int(s.data.dist_step) - 1] - float(s.data.disturbance)) < 1e-6
        else:  # the input disturbance moves y through the plant
            assert np.sign(ys[-1]) == np.sign(float(s.data.disturbance)) and abs(ys[-1]) > 1e-4


def test_bad_config_names_the_field():
    with pytest.raises(ValueError, match="scenario="):
        hrljax.make("setpoint_change", scenario="ramp")
    with pytest.raises(ValueError, match="pid_gains="):
        hrljax.make("output_adjustment", pid_gains=(1.0, 2.0))


@pytest.mark.parametrize("name", ["first_order", "online_tuning", "output_adjustment"])
def test_done_of_an_ended_episode_does_not_stick_after_auto_reset(name):
    env = hrljax.make(name, duration=0.3, event_time_low=0.1, event_time_high=0.2)  # 3 steps
    stack = wrap(env, batch_size=2)
    state = stack.reset(jax.random.PRNGKey(0))
    dones = []
    for _ in range(7):
        state = stack.step(state, jnp.zeros((2, env.action_size)))
        dones.append(float(state.done[0]))
    assert dones == [0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0]
