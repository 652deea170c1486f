"""``MjxEnv.physics_step`` with ``kinematics_done``: the first substep reuses the data's
kinematics (:func:`hrljax.envs.mjx_env.step_on_kinematics`) and must give what ``mjx.step`` gives.

Two models cover MJX's paths, each from a state whose constraints are active: the Panda
(implicit-fast integrator; joint 1 past its limit) and PointPush (Euler; the point pressed into
the block, a contact).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mujoco import mjx

import hrljax
from hrljax.envs.mjx_env import step_on_kinematics

OFFSETS = {"panda_reach": [3.0, 0, 0, 0, 0, 0, 0.1], "point_push": [0.0, 0.55, 0.0, 0.0]}
"""qpos offsets from the reset that make a constraint act (a joint limit; the point in the block)."""


@pytest.mark.parametrize("name", sorted(OFFSETS))
def test_step_on_kinematics_equals_mjx_step(name):
    env = hrljax.make(name)
    m, nu = env.mjx_model, env.mj_model.nu
    data = env.reset(jax.random.PRNGKey(0)).data
    data = data.replace(qpos=data.qpos + jnp.asarray(OFFSETS[name], jnp.float32))
    ctrl = jax.random.uniform(jax.random.PRNGKey(3), (nu,), minval=-1.0, maxval=1.0)

    @jax.jit
    def both(d):
        d = mjx.kinematics(m, d)
        return (mjx.step(m, d), step_on_kinematics(m, d),
                env.physics_step(d, ctrl), env.physics_step(d, ctrl, kinematics_done=True))

    ref, ours, frames_ref, frames_ours = both(data)
    assert np.abs(np.asarray(ref.qfrc_constraint)).max() > 1.0, f"{name}: no constraint acted"
    assert not np.allclose(np.asarray(frames_ref.qpos), np.asarray(data.qpos)), f"{name}: nothing moved"
    for field in ("qpos", "qvel", "qacc", "qfrc_constraint"):
        np.testing.assert_allclose(np.asarray(getattr(ours, field)), np.asarray(getattr(ref, field)), atol=1e-6,
                                   err_msg=f"{name}: {field} after one step")
        np.testing.assert_allclose(np.asarray(getattr(frames_ours, field)), np.asarray(getattr(frames_ref, field)),
                                   atol=1e-6, err_msg=f"{name}: {field} after {env.n_frames} substeps")
