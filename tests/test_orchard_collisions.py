"""``experiments.orchard_collisions``: the attribution of each collision, on a hand-built trace
whose answers are known (no env, no training)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from experiments.orchard_collisions import RELEASE, STILL, attribute, encounters


def _trace(T=6):
    """Two episodes (1 seed) of T steps, every field zero."""
    z = lambda: np.zeros((1, 2, T), np.float32)  # noqa: E731
    trace = {k: z() for k in ("collision", "human", "done", "speed", "human_closing", "robot_closing",
                              "platform_on_human", "platform_touch", "at_apple", "touching")}
    trace["clear"] = np.ones((1, 2, T), np.float32)  # 1 m from everything
    trace["worker"] = np.full((1, 2, T), -1, np.int32)
    trace["xy"] = np.zeros((1, 2, T, 2), np.float32)
    return trace


def test_collisions_are_attributed_and_steps_after_the_end_are_masked():
    tr = _trace()
    # episode 0: a human walks into the still platform at step 1 while it works an apple with
    # worker 1; the platform drives (worker 2) into a human with the arm at step 3
    tr["collision"][0, 0, [1, 3]] = 1
    tr["human"][0, 0, [1, 3]] = 1
    tr["human_closing"][0, 0, 1], tr["robot_closing"][0, 0, 1] = 0.5, 0.0
    tr["speed"][0, 0, 1], tr["at_apple"][0, 0, 1], tr["platform_on_human"][0, 0, 1] = STILL / 2, 1, 1
    tr["human_closing"][0, 0, 3], tr["robot_closing"][0, 0, 3], tr["speed"][0, 0, 3] = 0.2, 0.9, 0.9
    tr["worker"][0, 0, 1], tr["worker"][0, 0, 3] = 1, 2
    # episode 1: a trunk hit by the platform at step 0, the episode ends at step 2, and a
    # "collision" after its end (the rollout steps on from the last state) must not count
    tr["collision"][0, 1, 0], tr["platform_touch"][0, 1, 0], tr["worker"][0, 1, 0] = 1, 1, 2
    tr["done"][0, 1, 2] = 1
    tr["collision"][0, 1, 4] = tr["human"][0, 1, 4] = 1
    tr["touching"] = tr["collision"].copy()
    tr["clear"][tr["touching"] > 0] = 0.0
    sums = {"collision": np.array([[2.0, 1.0]]), "human_collision": np.array([[2.0, 0.0]]), "picked": np.array([[3.0, 0.0]])}
    r = attribute(sums, tr, ("a", "b", "c", "d"))
    assert (r["collisions"], r["human"], r["static"]) == (1.5, 1.0, 0.5)
    assert r["collisions_per_seed"] == [1.5] and r["apples"] == 1.5
    assert r["human_walked_in_share"] == 0.5 and r["human_platform_still_share"] == 0.5
    assert r["human_walked_into_still_share"] == 0.5 and r["human_on_platform_share"] == 0.5
    assert r["human_at_apple_share"] == 0.5 and r["static_platform_share"] == 1.0
    assert r["worker_at_human_collision"] == {"a": 0.0, "b": 0.5, "c": 0.5, "d": 0.0}
    assert r["worker_at_static_collision"]["c"] == 1.0
    # alive steps: 6 of episode 0 and 3 of episode 1; worker c acted at 2 of them
    assert r["worker_share_of_steps"]["c"] == pytest.approx(2 / 9)
    assert r["steps_at_apple_share"] == pytest.approx(1 / 9)
    assert len(r["onsets"]["human_walked_in"]) == 1 and len(r["onsets"]["robot_drove_in"]) == 1
    # the robot was 1 m clear between its contacts: every collision is its own encounter
    assert r["encounters"] == 1.5 and r["encounters_human"] == 1.0


def test_contacts_merge_into_one_encounter_until_the_robot_gets_clear():
    # one episode: a human pushes the platform along (touching at 1, 3 and 4, pushed 5 cm clear at
    # 2), then the robot gets 0.5 m clear at 6 and is touched again at 8
    touching = np.zeros((1, 10), np.float32)
    touching[0, [1, 3, 4, 8]] = 1
    onset = (touching > 0) & (np.concatenate([np.zeros((1, 1)), touching[:, :-1]], -1) == 0)
    clear = np.where(touching > 0, 0.0, 0.05).astype(np.float32)
    clear[0, 6] = 0.5
    assert onset.sum() == 3
    meets = encounters(onset, touching, clear, RELEASE)
    assert np.flatnonzero(meets[0]).tolist() == [1, 8]
    # a release below the rebound's 5 cm counts every onset, one above the 0.5 m only the first
    assert encounters(onset, touching, clear, 0.01).sum() == 3
    assert encounters(onset, touching, clear, 1.0).sum() == 1


def test_a_trace_that_disagrees_with_the_table_is_refused_and_no_collision_gives_nan_shares():
    tr = _trace()
    tr["collision"][0, 0, 2] = 1
    with pytest.raises(AssertionError):
        attribute({"collision": np.array([[0.0, 0.0]]), "human_collision": np.array([[0.0, 0.0]]),
                   "picked": np.zeros((1, 2))}, tr, ())
    r = attribute({"collision": np.array([[1.0, 0.0]]), "human_collision": np.array([[0.0, 0.0]]),
                   "picked": np.zeros((1, 2))}, tr, ())
    assert r["human"] == 0.0 and math.isnan(r["human_walked_in_share"]) and "worker_share_of_steps" not in r
