"""`MjxEnv.physics_step` with `kinematics_done`: the first substep reuses the data's
kinematics (`hrljax.envs.mjx_env.step_on_kinematics`) and must give what `mjx.step` gives.

Two models cover MJX's paths, each from a state whose constraints act: a three-joint arm built like
the Panda (`ARM`: implicit-fast integrator, CG, velocity actuators, a mocap body; joint 1 past its
limit, with the limit constraints that the committed Panda turns off, `build_xml.FLAGS`, on) and
PointMaze (Euler; the point pressed into a wall, a contact). One step each. The arm stands in for
the Panda itself, whose step took ~40 s to compile here against a few seconds; the Panda's own
tests step the env that uses the reuse (`tests/envs/test_panda.py` also checks that every
state's data holds the kinematics of its qpos, the precondition).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

import hrljax
from hrljax.envs.mjx_env import kinematics, mjx_step, step_on_kinematics

ARM = """<mujoco><compiler angle="radian" autolimits="true"/>
  <option timestep="0.025" gravity="0 0 0" integrator="implicitfast" solver="CG" iterations="1" ls_iterations="2"
          cone="pyramidal"><flag eulerdamp="disable"/></option>
  <default><geom contype="0" conaffinity="0"/></default>
  <worldbody>
    <body name="l1" pos="0 0 0.3"><joint name="j1" axis="0 0 1" range="-2.9 2.9" armature="0.1"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.05" mass="0.5"/>
      <body pos="0.3 0 0"><joint name="j2" axis="0 1 0" range="-1.7 1.7" armature="0.1"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.04" mass="0.4"/>
        <body pos="0.3 0 0"><joint name="j3" axis="0 1 0" range="-3.0 -0.07" armature="0.1"/>
          <geom type="capsule" fromto="0 0 0 0.2 0 0" size="0.03" mass="0.3"/><site name="ee" pos="0.2 0 0"/>
        </body></body></body>
    <body name="target" mocap="true" pos="0.5 0 0.3"><geom type="sphere" size="0.02"/></body>
  </worldbody>
  <actuator><velocity joint="j1" kv="400" ctrlrange="-2.2 2.2"/><velocity joint="j2" kv="400" ctrlrange="-2.2 2.2"/>
    <velocity joint="j3" kv="400" ctrlrange="-2.6 2.6"/></actuator></mujoco>"""
"""Three joints built like the Panda's (`envs_xml/panda/panda.xml`): its option line, armature,
velocity actuators of its gain, a joint range that excludes zero (its joint 4's) and a mocap body."""


def _arm():
    mj = mujoco.MjModel.from_xml_string(ARM)
    data = mjx.make_data(mjx.put_model(mj))
    return mj, data.replace(qpos=jnp.array([3.5, 0.3, -1.0]))  # joint 1 0.6 rad past its range of +-2.9


def _point_maze():
    env = hrljax.make("point_maze")
    reset = env.reset(jax.random.PRNGKey(0)).data
    data = mjx.make_data(mjx.put_model(env.mj_model))  # the constraint arrays sized for this model
    return env.mj_model, data.replace(qpos=reset.qpos + jnp.array([0.0, 0.45]), qvel=reset.qvel,  # into a wall
                                      mocap_pos=reset.mocap_pos, mocap_quat=reset.mocap_quat)


MODELS = {"arm": _arm, "point_maze": _point_maze}
"""A model and a data whose constraints act at the first step (a joint limit; the point in a wall)."""


@pytest.mark.parametrize("name", sorted(MODELS))
def test_step_on_kinematics_equals_mjx_step(name):
    mj, data = MODELS[name]()
    m = mjx.put_model(mj)
    data = data.replace(ctrl=jnp.full((mj.nu,), 0.5))  # joint 1 pushes on past its limit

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
    """The jitted calls named `name` anywhere in `jaxpr` (its sub-jaxprs included)."""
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
