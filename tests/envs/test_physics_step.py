"""``MjxEnv.physics_step`` with ``kinematics_done``: the first substep reuses the data's
kinematics (:func:`hrljax.envs.mjx_env.step_on_kinematics`) and must give what ``mjx.step`` gives.

Two models cover MJX's paths, each from a state whose constraints act: the Panda (implicit-fast
integrator; joint 1 past its limit, with the limit constraints that the committed model turns
off, ``build_xml.FLAGS``, turned back on) and PointMaze (Euler; the point pressed into a wall, a
contact). One step each: compiling a step costs ~15 s on 2 cores, and the Panda's own tests step
the env that uses the reuse (``tests/envs/test_panda.py`` also checks that every state's data
holds the kinematics of its qpos, the precondition).
"""

from __future__ import annotations

import copy

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

import hrljax
from hrljax.envs.mjx_env import kinematics, mjx_step, step_on_kinematics

OFFSETS = {"panda_reach": [3.0, 0, 0, 0, 0, 0, 0.1], "point_maze": [0.0, 0.45]}
"""qpos offsets from the reset that make a constraint act (a joint limit; the point in a wall)."""


@pytest.mark.parametrize("name", sorted(OFFSETS))
def test_step_on_kinematics_equals_mjx_step(name):
    env = hrljax.make(name)
    mj = copy.copy(env.mj_model)
    mj.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_LIMIT)  # the Panda's limits act (a no-op on PointMaze)
    m, nu = mjx.put_model(mj), mj.nu
    reset = env.reset(jax.random.PRNGKey(0)).data
    data = mjx.make_data(m).replace(  # the constraint arrays sized for this model
        qpos=reset.qpos + jnp.asarray(OFFSETS[name], jnp.float32), qvel=reset.qvel, mocap_pos=reset.mocap_pos,
        mocap_quat=reset.mocap_quat, ctrl=jnp.full((nu,), 0.5))  # joint 1 pushes on past its limit

    @jax.jit
    def both(d):
        d = mjx.kinematics(m, d)
        return mjx.step(m, d), step_on_kinematics(m, d)

    ref, ours = both(data)
    assert np.abs(np.asarray(ref.qfrc_constraint)).max() > 1.0, f"{name}: no constraint acted"
    assert not np.allclose(np.asarray(ref.qpos), np.asarray(data.qpos)), f"{name}: nothing moved"
    for field in ("qpos", "qvel", "qacc", "qfrc_constraint"):
        np.testing.assert_allclose(np.asarray(getattr(ours, field)), np.asarray(getattr(ref, field)), atol=1e-6,
                                   err_msg=f"{name}: {field} after one step")


PENDULUM = """<mujoco><worldbody><body><joint name="a" axis="0 1 0"/>
  <geom type="capsule" size="0.05" fromto="0 0 0 0 0 -0.5"/>
  <body pos="0 0 -0.5"><joint name="b" axis="0 1 0"/><geom type="capsule" size="0.05" fromto="0 0 0 0 0 -0.5"/></body>
</body></worldbody><actuator><motor joint="a"/></actuator></mujoco>"""
"""A double pendulum: two bodies of kinematics, small enough to trace in a moment."""


def _calls(jaxpr, name: str) -> list:
    """The jitted calls named ``name`` anywhere in ``jaxpr`` (its sub-jaxprs included)."""
    found = []
    for eqn in jaxpr.eqns:
        if eqn.primitive.name == "pjit" and eqn.params["name"] == name:
            found.append(eqn)
        for sub in jax.core.jaxprs_in_params(eqn.params):
            found += _calls(sub, name)
    return found


def test_the_kinematics_are_traced_and_batched_once_and_mjx_step_is_mjx_step_bit_for_bit(monkeypatch):
    m = mjx.put_model(mujoco.MjModel.from_xml_string(PENDULUM))
    d = mjx.make_data(m).replace(qpos=jnp.array([0.3, -0.2]), qvel=jnp.array([0.1, 0.0]), ctrl=jnp.array([0.5]))
    traces, plain = [], mjx.kinematics
    monkeypatch.setattr(mjx, "kinematics", lambda *args: traces.append(1) or plain(*args))

    def program(ds):  # the kinematics at two places under a vmap, as an env's reset and step have them
        return jax.vmap(lambda x: (kinematics(m, x), kinematics(m, x.replace(qpos=2.0 * x.qpos))))(ds)

    calls = _calls(jax.make_jaxpr(program)(jax.tree.map(lambda x: jnp.stack([x, x]), d)).jaxpr, "kinematics")
    assert len(traces) == 1 and len(calls) == 2
    assert calls[0].params["jaxpr"] is calls[1].params["jaxpr"]  # batched once, that form shared
    ours, ref = jax.jit(lambda x: (mjx_step(m, x), mjx.step(m, x)))(d)
    assert not np.array_equal(np.asarray(ref.qpos), np.asarray(d.qpos))
    for a, b in zip(jax.tree.leaves(ours), jax.tree.leaves(ref)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
