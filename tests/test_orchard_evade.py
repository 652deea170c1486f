"""``experiments.orchard_evade.evasive_command``: the scripted evasion leaves a walking human's path
(hand-built relative positions and velocities in the platform frame, no env)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import hrljax  # noqa: F401  (first: its XLA flags)
from experiments.orchard_evade import HEAD_ON, evasive_command


def test_a_human_crossing_from_the_left_is_left_behind_by_driving_straight_on():
    # 1 m to the left, walking right across the platform's nose: its path passes through the centre,
    # so the platform leaves it to the left of the human's motion, i.e. straight ahead
    v, turn = np.asarray(evasive_command(jnp.array([0.0, 1.0]), jnp.array([0.0, -0.8])))
    assert v == pytest.approx(1.0) and turn == pytest.approx(0.0)


def test_a_human_coming_at_the_platform_slightly_to_its_left_makes_it_turn_right():
    # ahead and to the left, walking at the platform and a little to its right: its path passes 7 cm
    # to the left of the centre, so the platform leaves towards its right (−y), nearly a quarter turn
    # from its heading: it turns right at full rate, creeping forwards
    v, turn = np.asarray(evasive_command(jnp.array([1.0, 0.2]), jnp.array([-0.8, -0.1])))
    assert 0.0 < v < 0.2 and turn == pytest.approx(-1.0)


def test_an_escape_behind_the_platform_backs_out_turning_the_rear_towards_it():
    # behind and to the left, walking along +x and a little to the right: the escape direction points
    # right and a little back, so the platform reverses (the smaller turn) and turns left
    v, turn = np.asarray(evasive_command(jnp.array([-1.0, 0.3]), jnp.array([0.8, -0.1])))
    assert -0.2 < v < 0.0 and turn == pytest.approx(1.0)


def test_the_command_is_batched_and_inside_the_action_box():
    rng = np.random.default_rng(0)
    rel, vel = rng.normal(size=(64, 2)), rng.normal(size=(64, 2))
    out = np.asarray(evasive_command(jnp.asarray(rel), jnp.asarray(vel)))
    assert out.shape == (64, 2) and np.all(np.abs(out) <= 1.0 + 1e-6)
    # where the human's line misses the platform, driving never takes it towards that line
    vn = vel / np.linalg.norm(vel, axis=-1, keepdims=True)
    miss = rel - np.sum(rel * vn, -1, keepdims=True) * vn
    clear = np.linalg.norm(miss, axis=-1) > HEAD_ON
    assert clear.sum() > 50
    towards_line = out[:, 0] * miss[:, 0]                            # the drive moves along the platform's x
    assert np.all(towards_line[clear] <= 1e-5)
