"""Observation attacks (docs/studies/hrl.md) against hand-checkable properties."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hrljax
from hrljax.attacks import (
    Heads,
    dependency_views,
    fgsm,
    fgsm_attack,
    fgsm_perturbation,
    make_noise,
    towards_zero,
    uniform_noise,
    untargeted,
)

BOUNDS = hrljax.make("point_maze").observation_bounds  # x, y, θ/2π, t/10: ranges 5, 5, 1, 50
RANGE = np.asarray(BOUNDS.high) - np.asarray(BOUNDS.low)


def _obs(key, n=64):
    u = jax.random.uniform(key, (n, 4))
    return jnp.asarray(BOUNDS.low) + u * jnp.asarray(RANGE)


def _linear(params, obs):
    """A differentiable stand-in for a network: f(s) = s W, float32 [B, 2]."""
    return obs @ params


def _critic(params, obs, action):
    """Q(s, a) = −‖a − tanh(s V)‖², float32 [B]: the best action depends on the state."""
    return -jnp.sum((action - jnp.tanh(obs @ V)) ** 2, axis=-1)


W = jnp.asarray([[1.0, -2.0], [0.5, 1.0], [-3.0, 0.25], [0.1, 0.2]])
V = jnp.asarray([[0.3, 0.1], [-0.2, 0.4], [0.5, -0.5], [0.02, 0.01]])
ACTOR = Heads(output=_linear, critic=_critic)
SCORES = Heads(output=_linear, discrete=True)
ACTOR_ONLY = Heads(output=_linear)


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
    for heads in (ACTOR, SCORES, ACTOR_ONLY):
        for targeted in (True, False):
            np.testing.assert_array_equal(fgsm_attack(heads, W, obs, 0.0, BOUNDS, targeted), obs)


@pytest.mark.parametrize("heads", [ACTOR, SCORES], ids=["actor_critic", "scores"])
@pytest.mark.parametrize("targeted", [True, False])
def test_fgsm_step_is_exactly_eps_range_per_dimension(heads, targeted):
    obs = _obs(jax.random.PRNGKey(4))
    objective = towards_zero(heads, W) if targeted else untargeted(heads, W, obs)
    delta = np.asarray(fgsm_perturbation(objective, obs, 0.07, BOUNDS))
    np.testing.assert_allclose(np.abs(delta), np.broadcast_to(0.07 * RANGE, delta.shape), rtol=1e-6)


def test_targeted_fgsm_moves_the_output_towards_zero():
    obs = _obs(jax.random.PRNGKey(5)) * 0.1  # well inside the bounds: no clipping
    clean = _linear(W, obs)
    moved = _linear(W, fgsm(towards_zero(ACTOR, W), obs, 0.001, BOUNDS))
    assert np.all(np.sum(np.asarray(moved) ** 2, -1) < np.sum(np.asarray(clean) ** 2, -1))


def test_untargeted_fgsm_lowers_the_clean_choice_or_the_critic_value():
    obs = _obs(jax.random.PRNGKey(8)) * 0.1
    # scores: the clean greedy choice loses probability
    label = np.argmax(np.asarray(_linear(W, obs)), -1)
    p = lambda s: np.take_along_axis(np.asarray(jax.nn.softmax(_linear(W, s))), label[:, None], -1)  # noqa: E731
    attacked = fgsm(untargeted(SCORES, W, obs), obs, 0.001, BOUNDS)
    assert np.all(p(attacked) < p(obs))
    # actor–critic: the critic values the attacked action less, at the true state
    attacked = fgsm(untargeted(ACTOR, W, obs), obs, 0.001, BOUNDS)
    assert np.all(np.asarray(_critic(None, obs, _linear(W, attacked))) < np.asarray(_critic(None, obs, _linear(W, obs))))
    # and it is a different attack from the targeted one
    assert not np.allclose(attacked, fgsm(towards_zero(ACTOR, W), obs, 0.001, BOUNDS))
    with pytest.raises(ValueError, match="critic"):
        untargeted(ACTOR_ONLY, W, obs)
    assert ACTOR.untargeted and SCORES.untargeted and not ACTOR_ONLY.untargeted


def test_fgsm_agrees_with_the_hand_computed_sign_for_a_linear_output():
    obs = jnp.asarray([[0.2, 0.1, 0.5, 3.0]])
    # targeted: J = −mean((sW)²) → ∇J ∝ −(sW) Wᵀ; the step follows its sign
    grad = -(obs @ W) @ W.T
    expected = obs + 0.01 * RANGE * np.where(np.asarray(grad) >= 0, 1.0, -1.0)
    np.testing.assert_allclose(fgsm(towards_zero(ACTOR, W), obs, 0.01, BOUNDS), expected, rtol=1e-6)
    # the traced switch picks the same step
    np.testing.assert_allclose(jax.jit(lambda t: fgsm_attack(ACTOR, W, obs, 0.01, BOUNDS, t))(True), expected,
                               rtol=1e-6)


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
