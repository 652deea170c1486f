"""`make bench`'s C side replays the MJX rollout's scene (`experiments.bench_envs.replay_inputs`)."""

import mujoco
import numpy as np
import pytest
from mujoco import rollout

from experiments.bench_envs import replay_inputs
from hrljax.envs.orchard import build_xml


def _scene(m, human_at, T=3):
    """Two envs of the orchard model at rest, zero controls; env 1 has human 0 at `human_at`."""
    B = 2
    xml_pose = np.zeros((m.nmocap, 3))  # each mocap body where the XML puts it
    for body, mocap in enumerate(m.body_mocapid):
        if mocap >= 0:
            xml_pose[mocap] = m.body_pos[body]
    pos = np.tile(xml_pose, (T, B, 1, 1))
    quat = np.zeros((T, B, m.nmocap, 4))
    quat[..., 0] = 1.0
    pos[:, 1, m.body_mocapid[m.body("human0").id]] = human_at
    return {"qpos": np.zeros((B, m.nq)), "qvel": np.zeros((B, m.nv)), "ctrl": np.zeros((T, B, m.nu)),
            "mocap_pos": pos, "mocap_quat": quat}


def test_replay_carries_the_mocap_poses_into_the_c_physics():
    m = mujoco.MjModel.from_xml_path(str(build_xml.XML_PATH))
    # a human standing inside the platform's capsule pushes it; the XML default pose is metres away
    recorded = _scene(m, human_at=(0.3, 0.0, 0.0))
    n_frames, nb = 2, 4
    start, control, spec = replay_inputs(m, recorded, n_frames, nb)
    S = mujoco.mjtState
    assert spec == S.mjSTATE_CTRL | S.mjSTATE_MOCAP_POS | S.mjSTATE_MOCAP_QUAT
    assert control.shape == (nb, 3 * n_frames, mujoco.mj_stateSize(m, spec))
    with rollout.Rollout(nthread=1) as r:
        states, _ = r.rollout([m] * nb, [mujoco.MjData(m)], start, control, control_spec=spec)
    qpos = states[:, -1, 1:1 + m.nq]  # FULLPHYSICS: time, then qpos
    assert np.allclose(qpos[0], 0.0) and np.allclose(qpos[2], 0.0)  # env 0: nothing near, no control
    assert qpos[1, 0] < -1e-3  # env 1: pushed away from the human, along -x
    np.testing.assert_array_equal(qpos[1], qpos[3])  # rollout i replays env i mod B


def test_replay_rejects_a_scene_of_the_wrong_size():
    m = mujoco.MjModel.from_xml_path(str(build_xml.XML_PATH))
    recorded = _scene(m, human_at=(0.3, 0.0, 0.0))
    recorded["mocap_pos"] = recorded["mocap_pos"][:, :, :-1]
    with pytest.raises(ValueError, match="values per step"):
        replay_inputs(m, recorded, 1, 2)
