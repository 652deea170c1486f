"""The plants against python-control's exact step responses, and RK4's order of accuracy."""

from __future__ import annotations

import control
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hrljax
from hrljax.envs.control import plants

FIRST = (plants.first_order(3.0, 2.0), control.tf([3.0], [2.0, 1.0]))
SECOND = (plants.second_order(3.0, 2.0, 0.25), control.tf([3.0], [4.0, 2 * 0.25 * 2.0, 1.0]))


def _exact(tf, dt, steps):
    t = np.arange(steps + 1) * dt
    return control.step_response(tf, T=t).outputs


@pytest.mark.parametrize("plant,tf", [FIRST, SECOND], ids=["first_order", "second_order"])
@pytest.mark.parametrize("dt", [0.1, 0.05])
def test_step_response_matches_python_control_over_20_s(plant, tf, dt):
    steps = int(round(20.0 / dt))
    y = np.asarray(plants.step_response(plant, dt, steps))
    np.testing.assert_allclose(y, _exact(tf, dt, steps), atol=1e-3)


@pytest.mark.parametrize("plant,tf", [FIRST, SECOND], ids=["first_order", "second_order"])
def test_rk4_error_falls_at_fourth_order_when_the_step_halves(plant, tf):
    # coarse steps, so that the integration error stands well above float32 rounding
    errors = []
    for dt in (0.8, 0.4):
        steps = int(round(16.0 / dt))
        y = np.asarray(plants.step_response(plant, dt, steps), np.float64)
        errors.append(np.max(np.abs(y - _exact(tf, dt, steps))))
    ratio = errors[0] / errors[1]
    assert 11.0 < ratio < 22.0, (errors, ratio)  # 2⁴ = 16


def test_lag_chain_matches_its_transfer_function():
    tf = control.tf([2.0], np.polymul(np.polymul([1.5, 1.0], [1.5, 1.0]), [1.5, 1.0]))
    y = np.asarray(plants.step_response(plants.lag_chain(2.0, 1.5, 3), 0.05, 400))
    np.testing.assert_allclose(y, _exact(tf, 0.05, 400), atol=1e-3)


def test_dead_time_delays_the_response_by_whole_steps():
    env = hrljax.make("second_order", scenario="constant")
    delayed = hrljax.make("second_order", dead_time=0.5)
    ys = []
    for e in (env, delayed):
        s, out = e.reset(jax.random.PRNGKey(0)), []
        for _ in range(60):
            s = e.step(s, jnp.ones(1))
            out.append(float(s.metrics["y"]))
        ys.append(np.array(out))
    np.testing.assert_allclose(ys[1][5:], ys[0][:-5], atol=1e-6)
    np.testing.assert_array_equal(ys[1][:5], 0.0)
