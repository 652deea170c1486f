"""The registry contract for tasks that share an MJCF model with a fully checked one
(`tests.envs.SIBLINGS`: four orchard worker tasks, two Panda tasks).

They step the same physics through the same base class and wrappers as the first task of their
model, on which `test_registry_loop.py` runs the whole contract (batching, tracing once, the
non-finite guard, auto-resets). What differs is each task's own observation, reward and reset
draws, so each gets `tests.envs.check_sibling` — shapes, bounds, finiteness and
key-determinism of its reset and steps — here from one unbatched program (reset, then a scan of
steps: about a third of the batched pair's compile time), or, for the siblings in
`tests.envs.CHECKED_IN`, in the file that compiles their reset and step anyway.
"""

from __future__ import annotations

import functools
import pathlib

import jax
import pytest

import hrljax
from tests.envs import CHECKED_IN, FULL, SIBLINGS, check_sibling, model_of

HERE = [n for n in SIBLINGS if n not in CHECKED_IN]


def test_every_registered_env_is_covered_and_siblings_share_a_fully_checked_model():
    assert sorted(FULL + SIBLINGS) == sorted(hrljax.registered()) and not set(FULL) & set(SIBLINGS)
    assert {"orchard", "panda_avoid", "point_maze"} <= set(FULL)
    models = {model_of(n) for n in FULL}
    assert all(model_of(n) in models and model_of(n).endswith(".xml") for n in SIBLINGS)
    assert set(CHECKED_IN) <= set(SIBLINGS)
    tests = pathlib.Path(__file__).parent
    for name, file in CHECKED_IN.items():  # each one checked where CHECKED_IN says
        text = (tests / file).read_text()
        assert "check_sibling(" in text and f'"{name}"' in text, f"{file} does not check {name}"


@functools.cache
def _sibling_rollout(name: str):
    """One jitted program: the bare env's reset and a scan of its steps over given actions."""
    env = hrljax.make(name)

    def rollout(key, actions):
        state = env.reset(key, env.default_params())

        def body(s, a):
            s = env.step(s, a)
            return s, (s.obs, s.reward, s.done)

        return state.obs, jax.lax.scan(body, state, actions)[1]

    return env, jax.jit(rollout)


@pytest.mark.parametrize("name", HERE)
@pytest.mark.slow
def test_sibling_task_reset_and_steps_are_finite_shaped_bounded_and_seeded(name):
    env, rollout = _sibling_rollout(name)
    check_sibling(name, env, rollout)
