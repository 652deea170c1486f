"""Named batch axes: a rare branch (reset, PPO update, delayed actor step) stays a branch under the
trainers' seed vmap, and the results do not change."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

import hrljax
from hrljax.agents.ddpg import make_train
from hrljax.agents.hrl.select import make_select
from hrljax.agents.td3 import TD3Config
from hrljax.batching import ENV_AXIS, SEED_AXIS, any_over, batched_once
from hrljax.envs import wrap
from tests.agents.test_select import PPO, WORKERS, SignProbe


def test_any_over_ors_over_the_bound_axes_and_skips_the_others():
    x = jnp.array([0, 1, 0])
    assert not bool(any_over(jnp.int32(0))) and bool(any_over(jnp.int32(1)))  # no vmap: itself
    np.testing.assert_array_equal(jax.vmap(lambda v: any_over(v, (SEED_AXIS,)), axis_name=SEED_AXIS)(x),
                                  [True, True, True])
    np.testing.assert_array_equal(jax.vmap(lambda v: any_over(v, (SEED_AXIS,)))(x), [False, True, False])
    grid = jnp.array([[0, 0], [0, 1]])  # [seeds, envs]
    both = jax.vmap(jax.vmap(lambda v: any_over(v), axis_name=ENV_AXIS), axis_name=SEED_AXIS)(grid)
    envs_only = jax.vmap(jax.vmap(lambda v: any_over(v, (ENV_AXIS, None)), axis_name=ENV_AXIS),
                         axis_name=SEED_AXIS)(grid)
    np.testing.assert_array_equal(both, [[True, True], [True, True]])
    np.testing.assert_array_equal(envs_only, [[False, False], [True, True]])


def test_a_batched_once_branch_is_batched_once_per_vmap_and_computes_the_same():
    """A `custom_vmap` inside the branch counts how often a `vmap` batches the branch's body:
    twice per vmap for a plain branch (JAX's cond rule), once per vmap through `batched_once`."""
    passes = []

    @jax.custom_batching.custom_vmap
    def counted(x):
        return x

    @counted.def_vmap
    def _rule(axis_size, in_batched, x):
        passes.append(axis_size)
        return x, in_batched[0]

    def program(wrap_branch):
        def per_env(x):
            branch = wrap_branch(lambda: counted(x) * 2.0 + 1.0)
            return jax.lax.cond(any_over(x > 2.5), branch, lambda: x)
        return jax.vmap(jax.vmap(per_env, axis_name=ENV_AXIS), axis_name=SEED_AXIS)

    grid = jnp.arange(6.0).reshape(2, 3)  # [seeds, envs]: an env of seed 1 is past 2.5
    plain = program(lambda f: f)(grid)
    assert len(passes) == 2  # the env vmap batches the plain branch twice
    passes.clear()
    once = program(batched_once)(grid)
    assert len(passes) == 1
    np.testing.assert_array_equal(once, plain)
    np.testing.assert_array_equal(once, grid * 2.0 + 1.0)  # one seed's env ended: every member takes the branch


def test_the_auto_reset_branch_is_one_jitted_call():
    env = hrljax.make("probe_constant")
    stack = wrap(env, batch_size=2)
    state = stack.reset(jax.random.PRNGKey(0))
    jaxpr = str(jax.make_jaxpr(stack.step)(state, jnp.zeros((2, env.action_size))))
    assert "cond[" in jaxpr and "name=restart" in jaxpr


def _named_and_unnamed(trainer, seeds=2):
    state = jax.jit(jax.vmap(trainer.init))(jax.random.split(jax.random.PRNGKey(3), seeds))
    named = jax.vmap(trainer.chunk, axis_name=SEED_AXIS)
    plain = jax.vmap(trainer.chunk)
    count = {name: str(jax.make_jaxpr(f)(state)).count("cond[") for name, f in (("named", named), ("plain", plain))}
    return jax.jit(named)(state), jax.jit(plain)(state), count


def _assert_same(a, b):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-6)


def test_the_hppo_update_and_the_resets_stay_branches_under_the_named_seed_vmap():
    trainer = make_select(dataclasses.replace(PPO, total_steps=400, chunk_steps=400), SignProbe(), WORKERS).trainer
    (named, m_named), (plain, m_plain), count = _named_and_unnamed(trainer)
    # the unnamed vmap turns the rollout-full update and the batch reset into selects
    assert count["named"] >= count["plain"] + 2, count
    _assert_same(named, plain)
    _assert_same(m_named, m_plain)


def test_td3s_delayed_actor_step_stays_a_branch_and_learns_the_same():
    config = TD3Config(num_envs=2, total_steps=400, chunk_steps=400, learning_starts=100, batch_size=16,
                       buffer_size=500, actor_hidden=(8,), critic_hidden=(8,), updates_per_step=2)
    trainer = make_train(config, hrljax.make("probe_constant"))
    (named, _), (plain, _), count = _named_and_unnamed(trainer)
    assert count["named"] > count["plain"], count
    _assert_same(named.learner, plain.learner)
