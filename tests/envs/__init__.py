"""Env tests. `FULL` and `SIBLINGS` split the registered envs by MJCF model for the
registry contract (`test_registry_loop.py`, `test_registry_siblings.py`); `check_sibling`
is the contract a sibling gets, run where its programs are compiled anyway (`CHECKED_IN`)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

import hrljax

SIBLING_STEPS = 12
"""Random-action steps of a sibling's check."""
CHECKED_IN = {"orchard_arm_reach": "test_orchard.py", "orchard_arm_avoid": "test_orchard.py",
              "panda_reach_avoid": "test_panda.py"}
"""Siblings whose check runs in the file that already compiles their jitted reset and step
(one MJX compile fewer each); the other siblings are checked in `test_registry_siblings.py`."""


def model_of(name: str) -> str:
    """The MJCF file a registered env steps (its own name for an env without one)."""
    return str(getattr(hrljax.make(name).unwrapped, "xml_path", name))


def _split_by_model() -> tuple[list[str], list[str]]:
    """(FULL, SIBLINGS): the first registered task of each MJCF model (and every env without
    one), and the other tasks on an already covered model."""
    full, siblings, seen = [], [], set()
    for name in hrljax.registered():
        model = model_of(name)
        (siblings if model in seen else full).append(name)
        seen.add(model)
    return full, siblings


FULL, SIBLINGS = _split_by_model()


def stepwise(reset, step):
    """`rollout(key, actions)` of `check_sibling` from a jitted `reset(key)` (default
    params) and `step(state, action)`, stepped in a Python loop: a file that compiled those
    already checks a sibling without another compile."""

    def rollout(key, actions):
        state = reset(key)
        first, out = state.obs, []
        for a in actions:
            state = step(state, a)
            out.append((state.obs, state.reward, state.done))
        return first, tuple(jnp.stack(x) for x in zip(*out))

    return rollout


def check_sibling(name: str, env, rollout) -> None:
    """A sibling task's contract: shapes, bounds and finiteness of its reset and of
    `SIBLING_STEPS` steps under random actions in the action box, declared sweep
    parameters, same key → same trajectory, other key → other start.

    Args:
      name: the registry name (for messages).
      env: the bare env `hrljax.make(name)`.
      rollout: `rollout(key, actions [T, act]) -> (obs [obs], (obs [T, obs], reward [T], done [T]))`:
        the reset's observation, then what each step returned.
    """
    low, high = env.action_bounds.low, env.action_bounds.high
    actions = jax.random.uniform(jax.random.PRNGKey(2), (SIBLING_STEPS, env.action_size), minval=low, maxval=high)
    a, b, c = (rollout(jax.random.PRNGKey(k), actions) for k in (7, 7, 8))
    first, (obs, reward, done) = a
    n = env.observation_size
    assert first.shape == (n,) and obs.shape == (SIBLING_STEPS, n)
    assert reward.shape == (SIBLING_STEPS,) and done.shape == (SIBLING_STEPS,)
    for o in (first[None], obs):
        assert bool(jnp.all(jnp.isfinite(o)))
        assert bool(jnp.all(env.observation_bounds.contains(o))), f"{name}: obs outside bounds: {o}"
    assert bool(jnp.all(jnp.isfinite(reward)))
    assert jax.tree.leaves(env.default_params()), f"{name} declares no sweep parameters"
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert not np.array_equal(np.asarray(a[0]), np.asarray(c[0])), f"{name}: reset ignores its key"
