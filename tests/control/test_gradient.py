"""Gradient PID tuning beats Ziegler–Nichols on held-out setpoint-change scenarios by a margin."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hrljax
from hrljax.control.gradient import GradientTuningConfig, scenario_costs, tune
from hrljax.control.ziegler_nichols import ultimate_gain, zn_gains
from hrljax.envs.control import pid_config


def test_gradient_tuning_from_zn_lowers_held_out_iae_below_zn_by_a_margin():
    env = hrljax.make("setpoint_change", duration=15.0)
    zn = jnp.asarray(zn_gains(ultimate_gain(env.plant(env.default_params()), env.dt)), jnp.float32)
    config = GradientTuningConfig(iterations=60, batch=8, learning_rate=0.1)
    gains, history = jax.jit(lambda k: tune(env, zn, k, config))(jax.random.PRNGKey(0))
    held_out = jax.random.split(jax.random.PRNGKey(123), 32)
    cost = jax.jit(lambda g: scenario_costs(env, pid_config(env.config), g, held_out)["iae"])
    iae_zn, iae_grad = float(np.mean(cost(zn))), float(np.mean(cost(gains)))
    assert iae_grad < 0.6 * iae_zn, (iae_grad, iae_zn, gains)
    assert np.all((np.asarray(gains) >= 0) & (np.asarray(gains) <= 10))
    assert float(np.mean(history[-10:])) < float(np.mean(history[:10]))


def test_gradient_tuning_config_names_the_field():
    with pytest.raises(ValueError, match="batch"):
        GradientTuningConfig(batch=0)
