"""The two physics backends (`"mjx"`, `"c"`) agree, and the C one batches as promised.

Contact-free steps from each env's own reset state agree to 1e-5 (both are float32 at the
interface; the C library computes in float64); resets are the same; with constraints acting (a
joint limit in PointPush, a ball landing on a plane) trajectories agree closely for the first
steps; the non-finite guard fires on the C backend (on MJX, `tests/envs/test_registry_loop.py`
checks it for every env); the C backend runs under `jit`, nested `vmap` (seeds × envs: one
callback per control step) and `lax.scan`, equal to unbatched steps.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hrljax
from hrljax.envs import physics as P
from tests.envs import FULL

MJCF = hrljax.registered(mjx_only=True)
CASES = [n if n in FULL else pytest.param(n, marks=pytest.mark.slow) for n in MJCF]
"""Every MJCF env; the default suite checks one task per model (`tests.envs.FULL`), the sibling
tasks on the same model are slow."""
FIELDS = ("qpos", "qvel", "xpos", "xmat", "site_xpos")


@functools.cache
def _env(name: str, physics: str):
    return hrljax.make(name, physics=physics)


@functools.cache
def _mjx_physics(xml_path, n_frames: int):
    """A jitted MJX `physics_step` per (model, n_frames): the envs sharing a model share it."""
    env = next(e for e in (_env(n, "mjx") for n in MJCF) if (e.xml_path, e.n_frames) == (xml_path, n_frames))
    return jax.jit(env.physics_step)


def _ctrl(env, key):
    """Random controls [nu] inside the actuators' control ranges (half of ±0.5 where unlimited)."""
    m = env.mj_model
    lo = np.where(m.actuator_ctrllimited, m.actuator_ctrlrange[:, 0], -0.5)
    hi = np.where(m.actuator_ctrllimited, m.actuator_ctrlrange[:, 1], 0.5)
    u = jax.random.uniform(key, (m.nu,))
    return jnp.asarray(lo + 0.5 * (hi - lo) * (u + 0.5), jnp.float32)


def test_resolve_physics_default_auto_env_var_and_errors(monkeypatch):
    monkeypatch.delenv(P.ENV_VAR, raising=False)
    on_device = "c" if jax.default_backend() == "cpu" else "mjx"
    assert P.resolve_physics("default") == P.DEFAULT == "mjx"
    assert P.resolve_physics("auto") == on_device
    assert P.resolve_physics("mjx") == "mjx" and P.resolve_physics("c") == "c"
    monkeypatch.setenv(P.ENV_VAR, "c")
    assert P.resolve_physics("default") == "c"
    assert P.resolve_physics("mjx") == "mjx"  # an explicit choice wins over the variable
    monkeypatch.setenv(P.ENV_VAR, "auto")
    assert P.resolve_physics("default") == on_device
    monkeypatch.setenv(P.ENV_VAR, "gpu")
    with pytest.raises(ValueError, match=P.ENV_VAR):
        P.resolve_physics("default")
    with pytest.raises(ValueError, match="physics must be one of"):
        P.resolve_physics("cuda")


@pytest.mark.parametrize("name", CASES)
def test_backends_agree_on_reset_and_a_contact_free_step(name):
    c, m = _env(name, "c"), _env(name, "mjx")
    assert (c.physics, m.physics) == ("c", "mjx")
    key = jax.random.PRNGKey(7)
    s_c, s_m = jax.jit(lambda k: (c.reset(k), m.reset(k)))(key)  # one program: one compile
    for a, b in zip(jax.tree.leaves(s_c), jax.tree.leaves(s_m)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    u = _ctrl(c, jax.random.PRNGKey(8))
    d_c = jax.jit(c.physics_step)(s_c.data, u)
    d_m = _mjx_physics(m.xml_path, m.n_frames)(s_m.data, u)
    for f in FIELDS + ("time", "mocap_pos", "mocap_quat"):
        # float32 rounding of large values (the house robot under a random control): relative 1e-6
        np.testing.assert_allclose(np.asarray(getattr(d_c, f)), np.asarray(getattr(d_m, f)), rtol=1e-6, atol=1e-5,
                                   err_msg=f)
    assert np.abs(np.asarray(d_c.qpos) - np.asarray(s_c.data.qpos)).max() > 1e-4  # it moved


def test_full_env_step_agrees_on_point_maze():
    """Three steps of at most 0.05 m from the start: clear of the walls, so contact-free."""
    c, m = _env("point_maze", "c"), _env("point_maze", "mjx")
    s_c = s_m = jax.jit(c.reset)(jax.random.PRNGKey(1))
    step_c, step_m = jax.jit(c.step), jax.jit(m.step)
    for t in range(3):
        a = jax.random.uniform(jax.random.PRNGKey(10 + t), (c.action_size,), minval=-0.2, maxval=0.2)
        s_c, s_m = step_c(s_c, a), step_m(s_m, a)
        np.testing.assert_allclose(np.asarray(s_c.obs), np.asarray(s_m.obs), atol=1e-5)
        np.testing.assert_allclose(float(s_c.reward), float(s_m.reward), atol=1e-5)


@pytest.mark.slow
def test_full_env_step_agrees_with_a_joint_limit_acting():
    """PointPush's block driven into its joint limit (±1.05 m): the limit constraint stops it;
    both backends agree over the first steps."""
    c, m = _env("point_push", "c"), _env("point_push", "mjx")
    d = c.make_data(jnp.array([0.0, 0.0, 0.0, 0.95]), jnp.array([0.0, 0.0, 0.0, 3.0]))
    step_c, step_m = jax.jit(c.physics_step), _mjx_physics(m.xml_path, m.n_frames)
    d_c = d_m = d
    u = jnp.array([0.3, -0.2])
    for _ in range(4):
        d_c, d_m = step_c(d_c, u), step_m(d_m, u)
        np.testing.assert_allclose(np.asarray(d_c.qpos), np.asarray(d_m.qpos), atol=1e-4)
        np.testing.assert_allclose(np.asarray(d_c.qvel), np.asarray(d_m.qvel), atol=1e-3)
    # the limit acted: the block stopped at it instead of moving 3 m/s × 0.4 s past 0.95
    assert 1.0 < float(d_c.qpos[3]) < 1.07 and abs(float(d_c.qvel[3])) < 0.5


@pytest.mark.slow
def test_full_env_step_agrees_with_the_point_pushing_the_block():
    """PointPush's point 5 cm from the block, driven into it at 1 m/s (their contact pair), for
    four control steps of 0.1 s: both push the block about as far. The model's solver runs one
    Newton iteration per substep, and the two implementations then part by centimetres, not by
    float tolerance (the ball below, with MuJoCo's default solver, agrees to 1 mm)."""
    c, m = _env("point_push", "c"), _env("point_push", "mjx")
    step_c, step_m = jax.jit(c.physics_step), _mjx_physics(m.xml_path, m.n_frames)
    d_c = d_m = c.make_data(jnp.array([0.0, 0.25, 0.0, 0.0]))
    u = jnp.array([0.0, 1.0])
    for _ in range(4):
        d_c, d_m = step_c(d_c, u), step_m(d_m, u)
        np.testing.assert_allclose(np.asarray(d_c.qpos), np.asarray(d_m.qpos), atol=3e-2)
    for d in (d_c, d_m):  # pushed, not passed through: the gap stays closed, at most 1 cm deep
        assert float(d.qpos[3]) > 0.2 and float(d.qpos[1]) < float(d.qpos[3]) + 0.3 + 0.01


BALL = """<mujoco>
  <option timestep="0.005"/>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <body name="ball" pos="0 0 0.2">
      <freejoint name="ball"/>
      <geom name="ball" type="sphere" size="0.1" mass="1"/>
      <site name="top" pos="0 0 0.1"/>
    </body>
  </worldbody>
  <actuator><motor name="push_x" joint="ball" gear="1 0 0 0 0 0"/></actuator>
</mujoco>"""


def test_contacts_agree_for_the_first_steps(tmp_path):
    """A ball dropped on a plane and pushed sideways (sliding friction): 12 control steps of 4
    substeps, landing in the third; positions agree to 1 mm, and it does not sink."""
    import mujoco
    from mujoco import mjx

    path = tmp_path / "ball.xml"
    path.write_text(BALL)
    model = mujoco.MjModel.from_xml_path(str(path))
    c, mm = P.CPhysics(path, model, n_frames=4), mjx.put_model(model)

    @jax.jit
    def step_m(d, u):
        d = d.replace(ctrl=u)
        return jax.lax.fori_loop(0, 4, lambda _, x: mjx.step(mm, x), d)

    d = mjx.make_data(mm).replace(qpos=jnp.asarray(model.qpos0), qvel=jnp.zeros(6).at[2].set(-1.0))
    d_c = d_m = d
    u = jnp.array([2.0])
    step_c = jax.jit(c.step)
    for _ in range(12):
        d_c, d_m = step_c(d_c, u), step_m(d_m, u)
        np.testing.assert_allclose(np.asarray(d_c.qpos), np.asarray(d_m.qpos), atol=1e-3)
        np.testing.assert_allclose(np.asarray(d_c.site_xpos), np.asarray(d_m.site_xpos), atol=1e-3)
    assert abs(float(d_c.qpos[2]) - 0.1) < 5e-3 and float(d_c.qpos[0]) > 0.02  # resting on it, pushed


def test_nonfinite_guard_fires_on_the_c_backend():
    env = _env("point_maze", "c")
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    zero, nan = jnp.zeros(env.action_size), jnp.full(env.action_size, jnp.nan)
    poisoned = state.replace(data=state.data.replace(qpos=state.data.qpos.at[0].set(jnp.nan)))
    for bad, action in ((poisoned, zero), (state, nan)):
        after = jax.jit(env.step)(bad, action)
        assert float(after.done) == 1.0 and float(after.metrics["nonfinite"]) == 1.0
        np.testing.assert_array_equal(np.asarray(after.obs), np.asarray(bad.obs))
    clean = jax.jit(env.step)(state, zero)
    assert float(clean.metrics["nonfinite"]) == 0.0


def test_c_host_reports_a_reset_element_as_nonfinite():
    """MuJoCo resets a diverging element instead of returning NaN; the host marks it NaN."""
    env = _env("point_push", "c")
    d = env.make_data(jnp.zeros(env.mj_model.nq))
    args = [np.stack([np.asarray(x)] * 2) for x in (d.time, d.qpos, d.qvel, d.act, d.qacc_warmstart,
                                                      jnp.zeros(env.mj_model.nu), d.mocap_pos, d.mocap_quat)]
    args[5][0] = np.nan
    out = env._c.host_step(np.concatenate([a.reshape(2, -1) for a in args], 1).astype(np.float32))
    nq, nv = env.mj_model.nq, env.mj_model.nv
    t, q, v = out[:, 0], out[:, 1:1 + nq], out[:, 1 + nq:1 + nq + nv]
    assert np.isnan(q[0]).all() and np.isnan(v[0]).all()
    assert np.isfinite(q[1]).all() and t[1] == pytest.approx(env.dt)


def test_nested_vmap_is_one_callback_per_step_and_matches_unbatched():
    env = _env("point_push", "c")
    keys = jax.random.split(jax.random.PRNGKey(2), 6).reshape(2, 3, 2)
    acts = jax.random.uniform(jax.random.PRNGKey(3), (4, 2, 3, env.action_size), minval=-1.0, maxval=1.0)
    reset, step = jax.vmap(jax.vmap(env.reset)), jax.vmap(jax.vmap(env.step))

    @jax.jit
    def run(keys, acts):
        return jax.lax.scan(lambda s, a: (step(s, a), s.obs), reset(keys), acts)

    run(keys, acts)  # compiles (tracing calls no host function)
    before = env._c.calls
    final, _ = run(keys, acts)
    jax.block_until_ready(final)
    assert env._c.calls - before == acts.shape[0]
    one = jax.jit(env.step)
    s = jax.jit(env.reset)(keys[1, 2])
    for t in range(acts.shape[0]):
        s = one(s, acts[t, 1, 2])
    np.testing.assert_allclose(np.asarray(final.data.qpos[1, 2]), np.asarray(s.data.qpos), atol=1e-6)
