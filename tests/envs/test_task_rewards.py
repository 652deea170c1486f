"""The orchard and Panda tasks keep their recorded behaviour: rewards, dones, observations and
metrics on a fixed pseudo-random action sequence.

`tests/envs/data/task_rewards.npz` is the golden record: for each case of `CASES`, two
episodes (reset keys `split(PRNGKey(7), 2)`) of `STEPS` steps of the bare env under the actions
of `actions` (uniform in [−1, 1], the arm idle on steps 8–11 so the orchard's stowing runs too).
The test replays them and compares to 1e-5; it also checks that the logged reward terms
(`reward/<name>` in `State.metrics`) add up to the reward.

`record(name, overrides)` is the rollout both the recording and the check run.
"""

from __future__ import annotations

import functools
import pathlib

import jax
import numpy as np
import pytest

import hrljax

DATA = pathlib.Path(__file__).parent / "data" / "task_rewards.npz"
STEPS = 20
B = 2
CASES = {
    "orchard": ("orchard", {}),
    "orchard_arm_reach": ("orchard_arm_reach", {}),
    "orchard_arm_avoid": ("orchard_arm_avoid", {}),
    "orchard_base_reach": ("orchard_base_reach", {}),
    "orchard_base_avoid": ("orchard_base_avoid", {}),
    "orchard_humans": ("orchard", {"observe_humans": True, "humans_yield": True}),
    "orchard_base_avoid_lane": ("orchard_base_avoid", {"avoid_start": "lane", "observe_humans": True}),
    "panda_reach_avoid": ("panda_reach_avoid", {}),
    "panda_reach": ("panda_reach", {}),
    "panda_avoid": ("panda_avoid", {}),
    "panda_margin": ("panda_reach_avoid", {"reward_margin": 0.05, "end_on_success": True}),
}
"""Case name → (registered env, config overrides)."""
DEFAULT = ("orchard",)
"""Cases of the default suite (the others, each another env program to compile, are slow)."""
PARAMS = [c if c in DEFAULT else pytest.param(c, marks=pytest.mark.slow) for c in CASES]
ORCHARD_METRICS = ("picked", "apples", "touching", "collision", "human_collision", "base_travel", "arm_path")
"""The orchard's metrics before the reward terms were logged."""
PANDA_METRICS = ("success", "collision", "colliding", "r_t", "r_o", "r_s", "d_min", "d_target", "table")
"""The Panda's metrics before the reward terms were logged."""


def actions(action_size: int) -> jax.Array:
    """float32 [STEPS, B, action_size]: the fixed action sequence (uniform in [−1, 1] from
    `PRNGKey(11)`; for the orchard's arm tasks and the full task, the six arm components are
    0 on steps 8–11)."""
    a = jax.random.uniform(jax.random.PRNGKey(11), (STEPS, B, action_size), minval=-1.0, maxval=1.0)
    if action_size in (6, 8):
        a = a.at[8:12, :, :6].set(0.0)
    return a


@functools.cache
def record(name: str, overrides: tuple = ()) -> dict[str, np.ndarray]:
    """The rollout of env `name` (with `overrides`, `(field, value)` pairs): `obs0` [B, obs],
    then per step `reward`, `done` [STEPS, B], `obs` [STEPS, B, obs] and each metric
    `metric/<key>` [STEPS, B]."""
    env = hrljax.make(name, **dict(overrides))
    acts = actions(env.action_size)

    def episode(key, a):
        state = env.reset(key)

        def body(s, act):
            s = env.step(s, act)
            return s, (s.obs, s.reward, s.done, s.metrics)

        _, (obs, reward, done, metrics) = jax.lax.scan(body, state, a)
        return state.obs, obs, reward, done, metrics

    keys = jax.random.split(jax.random.PRNGKey(7), B)
    obs0, obs, reward, done, metrics = jax.jit(jax.vmap(episode, in_axes=(0, 1), out_axes=(0, 1, 1, 1, 1)))(keys, acts)
    out = dict(obs0=obs0, obs=obs, reward=reward, done=done, **{f"metric/{k}": v for k, v in metrics.items()})
    return {k: np.asarray(v) for k, v in out.items()}


def _case(case: str) -> dict[str, np.ndarray]:
    name, overrides = CASES[case]
    return record(name, tuple(sorted(overrides.items())))


@pytest.mark.parametrize("case", PARAMS)
def test_the_task_gives_the_recorded_rewards_dones_observations_and_metrics(case):
    saved = np.load(DATA)
    got = _case(case)
    old = ORCHARD_METRICS if case.startswith("orchard") else PANDA_METRICS
    for key in ("obs0", "obs", "reward", "done") + tuple(f"metric/{k}" for k in old):
        np.testing.assert_allclose(got[key], saved[f"{case}:{key}"], rtol=1e-5, atol=1e-5, err_msg=f"{case} {key}")


@pytest.mark.parametrize("case", PARAMS)
def test_the_logged_reward_terms_add_up_to_the_reward(case):
    got = _case(case)
    terms = [v for k, v in got.items() if k.startswith("metric/reward/")]
    assert terms, f"{case}: no `reward/<term>` metrics"
    np.testing.assert_allclose(np.sum(terms, 0), got["reward"], rtol=1e-5, atol=1e-5)
