"""The PID against a plain-Python loop, and Ziegler–Nichols on a plant with a closed-form answer."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hrljax.control.pid import PIDConfig, pid_init, pid_step
from hrljax.control.ziegler_nichols import Ultimate, ultimate_gain, zn_gains
from hrljax.envs.control import plants


def _reference(config, gains, errors, measurements):
    """The textbook discrete PID, one float at a time."""
    kp, ki, kd = gains
    integral, prev_e, prev_y, out = 0.0, errors[0], measurements[0], []
    for e, y in zip(errors, measurements):
        integral = min(max(integral + e * config.dt, -config.integral_limit), config.integral_limit)
        d = -(y - prev_y) / config.dt if config.derivative_on_measurement else (e - prev_e) / config.dt
        out.append(min(max(kp * e + ki * integral + kd * d, config.u_min), config.u_max))
        prev_e, prev_y = e, y
    return np.array(out)


@pytest.mark.parametrize("on_measurement", [False, True])
def test_pid_matches_python_loop_with_limits_and_windup_clamp(on_measurement):
    config = PIDConfig(dt=0.1, u_min=-4.0, u_max=6.0, integral_limit=1.5, derivative_on_measurement=on_measurement)
    rng = np.random.default_rng(0)
    errors = np.concatenate([np.full(30, 2.0), rng.normal(0, 1.5, 70)]).astype(np.float32)  # winds up, then noise
    measurements = rng.normal(0, 1.0, 100).astype(np.float32)
    gains = (2.0, 3.0, 0.2)

    def body(state, xs):
        return pid_step(config, state, jnp.array(gains), *xs)

    final, u = jax.lax.scan(body, pid_init(errors[0], measurements[0]), (jnp.array(errors), jnp.array(measurements)))
    ref = _reference(config, gains, errors.astype(np.float64), measurements.astype(np.float64))
    np.testing.assert_allclose(np.asarray(u), ref, atol=1e-4)
    assert np.any(ref == config.u_max) and np.any(ref == config.u_min)  # both limits were exercised
    assert float(jnp.abs(final.integral)) <= config.integral_limit
    assert np.any(np.isclose(np.cumsum(errors[:30] * 0.1), 1.5, atol=0.11))  # the clamp was reached


def test_pid_is_batched():
    config = PIDConfig()
    gains = jnp.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    _, u = pid_step(config, pid_init(jnp.zeros(2)), gains, jnp.array([2.0, 2.0]), jnp.zeros(2))
    np.testing.assert_allclose(np.asarray(u), [2.0, 0.2], rtol=1e-6)


def test_ziegler_nichols_finds_ultimate_gain_of_a_third_order_lag():
    gain, tau = 2.0, 1.5
    exact = Ultimate(gain=8.0 / gain, period=2 * math.pi * tau / math.sqrt(3))
    found = {dt: ultimate_gain(plants.lag_chain(gain, tau, 3), dt=dt, horizon=150.0) for dt in (0.01, 0.005)}
    assert abs(found[0.005].gain - exact.gain) / exact.gain < 0.01, found
    assert abs(found[0.005].period - exact.period) / exact.period < 0.005, found
    # the remaining error is the sampling's half-step lag: it halves with dt
    ratio = (exact.gain - found[0.01].gain) / (exact.gain - found[0.005].gain)
    assert 1.5 < ratio < 3.0, (found, ratio)


def test_ziegler_nichols_table_and_no_ultimate_gain():
    np.testing.assert_allclose(zn_gains(Ultimate(10.0, 2.0)), [6.0, 6.0, 1.5])
    np.testing.assert_allclose(zn_gains(Ultimate(10.0, 2.0), "PI"), [4.5, 2.7, 0.0])
    with pytest.raises(ValueError, match="no finite ultimate gain"):
        ultimate_gain(plants.first_order(1.0, 1.0), dt=0.001, horizon=5.0, k_max=50.0)
    with pytest.raises(ValueError, match="rule="):
        zn_gains(Ultimate(1.0, 1.0), "PD")
