"""The orchard model variants of ``experiments.orchard_model_variants``: what each keeps."""

import mujoco
import numpy as np
import pytest
from mujoco import rollout

from experiments.orchard_model_variants import variant_spec
from hrljax.envs.orchard import build_xml


def _trajectory(m, ctrl):
    """qpos of one C rollout from the model's rest state under ``ctrl`` [T, nu]: [T, nq]."""
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    d = mujoco.MjData(m)
    d.qpos[:] = 0.0  # the arm stretched out at the home pose of the platform
    start = np.zeros(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, start, spec)
    with rollout.Rollout(nthread=1) as r:
        states, _ = r.rollout(m, [mujoco.MjData(m)], start[None], ctrl[None])
    return states[0, :, 1:1 + m.nq]


def test_no_visual_keeps_the_physics_and_drops_what_meets_nothing():
    model = mujoco.MjModel.from_xml_path(str(build_xml.XML_PATH))
    lean = variant_spec("no_visual").compile()
    assert lean.npair == model.npair and lean.nbody == model.nbody - build_xml.N_APPLES
    assert lean.ngeom < model.ngeom and lean.nv == model.nv
    # the arm swings down into the floor and the platform drives: contacts with the floor happen
    ctrl = np.tile(np.array([0.5, 0.2, 0.3, 0.0, 1.5, 1.5, 0.0, 1.5, 0.0]), (300, 1))
    full, thin = _trajectory(model, ctrl), _trajectory(lean, ctrl)
    assert np.abs(full[-1] - full[0]).max() > 0.5  # it moved
    np.testing.assert_allclose(thin, full, atol=1e-9)


def test_culled_keeps_one_trunk_one_crate_and_both_humans():
    m = variant_spec("culled").compile()
    pairs = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, m.pair_geom2[i]) for i in range(m.npair)}
    assert pairs & {f"trunk{i}" for i in range(build_xml.N_TREES)} == {"trunk0"}
    assert pairs & {f"crate{i}" for i in range(build_xml.N_CRATES)} == {"crate0"}
    assert {f"human{i}" for i in range(build_xml.N_HUMANS)} <= pairs
    assert m.nmocap == 1 + 1 + build_xml.N_HUMANS


def test_no_contacts_turns_contacts_off_and_unknown_names_are_refused():
    m = variant_spec("no_contacts").compile()
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    with pytest.raises(ValueError, match="variant 'fast'"):
        variant_spec("fast")
