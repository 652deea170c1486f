"""Bad input fails loudly and names the thing: env names, overrides, MJCF files. (NaN physics:
`test_registry_loop.py`, which checks it for every MJX env.)"""

from __future__ import annotations

import pytest

import hrljax
from hrljax.envs.loader import MjcfError, load_model
from hrljax.envs.mjx_env import MjxEnv


def test_unknown_env_lists_registered():
    with pytest.raises(ValueError, match="unknown env 'point_mase'.*point_maze.*point_push"):
        hrljax.make("point_mase")


def test_unknown_override_lists_valid():
    with pytest.raises(ValueError, match=r"unknown override\(s\) scael .*valid: scale, start_range"):
        hrljax.make("point_maze", scael=2.0)


@pytest.mark.parametrize(
    "override, pattern",
    [
        ({"scale": "big"}, "scale='big'.*expected float"),
        ({"episode_length": 2.5}, "episode_length=2.5.*expected int"),
        ({"n_frames": True}, "n_frames=True.*expected int"),
        ({"scale": -1.0}, "scale must be > 0"),
        ({"episode_length": 0}, "episode_length must be >= 1"),
    ],
)
def test_ill_typed_or_out_of_range_override(override, pattern):
    with pytest.raises(ValueError, match=pattern):
        hrljax.make("point_maze", **override)


def test_int_accepted_for_float_override():
    env = hrljax.make("point_maze", scale=2)
    assert float(env.default_params().scale) == 2.0


BROKEN = """<mujoco>
  <worldbody>
    <body>
      <joint type="hinge"/>
      <geom type="sphere" size="oops"/>
    </body>
  </worldbody>
</mujoco>
"""


def test_malformed_xml_names_file_and_line(tmp_path):
    path = tmp_path / "broken.xml"
    path.write_text(BROKEN)
    with pytest.raises(MjcfError) as err:
        load_model(path)
    assert str(path) in str(err.value) and "line 5" in str(err.value)
    assert err.value.line == 5


def test_compile_error_names_file(tmp_path):
    path = tmp_path / "dangling.xml"
    path.write_text('<mujoco><actuator><motor joint="nope"/></actuator></mujoco>')
    with pytest.raises(MjcfError, match=str(path)):
        load_model(path)


def test_missing_xml_names_path(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.xml"):
        load_model(tmp_path / "missing.xml")


def test_mjx_env_with_bad_xml_names_file(tmp_path):
    class Dummy(MjxEnv):
        observation_bounds = action_bounds = None
        _reset = _step = None

    path = tmp_path / "broken.xml"
    path.write_text(BROKEN)
    with pytest.raises(MjcfError, match="broken.xml, line 5"):
        Dummy(path, n_frames=1)
