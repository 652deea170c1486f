"""Observation attacks (SPEC §4) against hand-checkable properties."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hrljax
from hrljax.attacks import dependency_views, fgsm, fgsm_perturbation, make_noise, uniform_noise

BOUNDS = hrljax.make("point_maze").observation_bounds  # x, y, θ/2π, t/10: ranges 5, 5, 1, 50
RANGE = np.asarray(BOUNDS.high) - np.asarray(BOUNDS.low)


def _obs(key, n=64):
    u = jax.random.uniform(key, (n, 4))
    return jnp.asarray(BOUNDS.low) + u * jnp.asarray(RANGE)


def _linear(params, obs):
    """A differentiable stand-in for a network: f(s) = s W, float32 [B, 2]."""
    return obs @ params


W = jnp.asarray([[1.0, -2.0], [0.5, 1.0], [-3.0, 0.25], [0.1, 0.2]])


@pytest.mark.parametrize("eps", [0.05, 0.3])
def test_noise_stays_within_eps_range_and_the_bounds(eps):
    obs = _obs(jax.random.PRNGKey(0), 512)
    noisy = uniform_noise(obs, jax.random.PRNGKey(1), eps, BOUNDS)
    delta = np.abs(np.asarray(noisy - obs))
    assert np.all(delta <= eps * RANGE + 1e-5)
    assert np.all(np.asarray(noisy) >= BOUNDS.low - 1e-6) and np.all(np.asarray(noisy) <= BOUNDS.high + 1e-6)
    # it does perturb every dimension, by up to nearly the whole budget
    assert np.all(delta.max(axis=0) > 0.8 * eps * RANGE)


def test_eps_zero_is_the_identity_for_every_attack():
    obs = _obs(jax.random.PRNGKey(2))
    np.testing.assert_array_equal(uniform_noise(obs, jax.random.PRNGKey(3), 0.0, BOUNDS), obs)
    for targeted in (True, False):
        np.testing.assert_array_equal(fgsm(_linear, W, obs, 0.0, BOUNDS, targeted), obs)


@pytest.mark.parametrize("targeted", [True, False])
def test_fgsm_step_is_exactly_eps_range_per_dimension(targeted):
    obs = _obs(jax.random.PRNGKey(4))
    delta = np.asarray(fgsm_perturbation(_linear, W, obs, 0.07, BOUNDS, targeted))
    np.testing.assert_allclose(np.abs(delta), np.broadcast_to(0.07 * RANGE, delta.shape), rtol=1e-6)


def test_fgsm_moves_the_output_towards_its_target():
    obs = _obs(jax.random.PRNGKey(5)) * 0.1  # well inside the bounds: no clipping
    clean = _linear(W, obs)
    towards_zero = _linear(W, fgsm(_linear, W, obs, 0.001, BOUNDS, True))
    away = _linear(W, fgsm(_linear, W, obs, 0.001, BOUNDS, False))
    # targeted: closer to 0 than the clean output; non-targeted: closer to −f(s_clean)
    assert np.all(np.sum(np.asarray(towards_zero) ** 2, -1) < np.sum(np.asarray(clean) ** 2, -1))
    assert np.all(np.sum(np.asarray(away + clean) ** 2, -1) < np.sum(np.asarray(2 * clean) ** 2, -1))


def test_fgsm_agrees_with_the_hand_computed_sign_for_a_linear_output():
    obs = jnp.asarray([[0.2, 0.1, 0.5, 3.0]])
    # targeted: L = −mean((sW)²) → ∇L = −sW Wᵀ (×2/k); the step follows its sign
    grad = -(obs @ W) @ W.T
    expected = obs + 0.01 * RANGE * np.where(np.asarray(grad) >= 0, 1.0, -1.0)
    np.testing.assert_allclose(fgsm(_linear, W, obs, 0.01, BOUNDS, True), expected, rtol=1e-6)


def test_dependency_types_perturb_the_right_levels():
    noise = make_noise(BOUNDS)
    obs = _obs(jax.random.PRNGKey(6))
    key = jax.random.PRNGKey(7)
    views = {t: dependency_views(noise, None, obs, key, 0.1, t) for t in (1, 2, 3, 4)}
    m1, w1 = views[1]
    assert not np.allclose(m1, obs)
    np.testing.assert_array_equal(m1, w1)                       # 1: one draw to both
    m2, w2 = views[2]
    assert not np.allclose(m2, obs) and not np.allclose(w2, obs) and not np.allclose(m2, w2)  # 2: two draws
    m3, w3 = views[3]
    assert not np.allclose(m3, obs)
    np.testing.assert_array_equal(w3, obs)                      # 3: the manager's only
    m4, w4 = views[4]
    np.testing.assert_array_equal(m4, obs)                      # 4: the worker's only
    assert not np.allclose(w4, obs)
    # the type is traceable: one compiled function serves all four
    traced = jax.jit(lambda t: dependency_views(noise, None, obs, key, 0.1, t))
    for t in (1, 2, 3, 4):
        for a, b in zip(traced(t), views[t]):
            np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-5)  # jit may fuse ops differently
