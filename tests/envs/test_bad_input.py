"""Bad input fails loudly and names the thing: env names, overrides, MJCF files. (NaN physics:
`test_registry_loop.py`, which checks it for every MJX env.)"""

from __future__ import annotations

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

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
        ({"scale": -1.0}, "PointConfig.scale=-1.0: must be a finite number > 0"),
        ({"episode_length": 0}, r"PointConfig.episode_length=0: must be an integer in \[1, 2147483647\]"),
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


def _model(body: str, asset: str = "", compiler: str = "") -> str:
    return (f"<mujoco>\n  {compiler}\n  <asset>\n    {asset}\n  </asset>\n  <worldbody>\n    <body>\n"
            f"      <joint type=\"hinge\"/>\n      {body}\n    </body>\n  </worldbody>\n</mujoco>\n")


GEOM = '<geom type="sphere" size="0.1"/>'


@pytest.mark.parametrize("text, line, problem", [
    (_model(GEOM + '<gizmo name="g"/>'), 9, "unknown element <gizmo>"),
    (_model('<geom type="sphere" size="0.1" colour="red"/>'), 9, "unknown attribute 'colour' of <geom>"),
    (_model('<geom type="cube" size="0.1"/>'), 9, 'attribute type="cube" of <geom> is not one of'),
    (_model('<geom type="mesh" mesh="arm"/>', '<mesh name="arm" file="meshes/arm.stl"/>'), 4,
     "missing asset file {dir}/meshes/arm.stl"),
    (_model('<geom type="mesh" mesh="arm"/>', '<mesh name="arm" file="arm.stl"/>', '<compiler meshdir="parts"/>'), 4,
     "missing asset file {dir}/parts/arm.stl"),
    (_model(GEOM).replace("</body>", ""), None, "not well-formed XML"),
], ids=["unknown-element", "unknown-attribute", "bad-keyword", "missing-mesh", "missing-mesh-meshdir", "unclosed"])
def test_malformed_mjcf_names_file_line_and_problem(tmp_path, text, line, problem):
    path = tmp_path / "model.xml"
    path.write_text(text)
    with pytest.raises(MjcfError) as err:
        load_model(path)
    message = str(err.value)
    assert message.startswith(f"bad MJCF in {path}") and problem.format(dir=tmp_path) in message, message
    if line is not None:
        assert err.value.line == line and f"{path}, line {line}: " in message


@settings(max_examples=20, deadline=None)
@given(name=st.from_regex(r"[a-z]{3,8}", fullmatch=True), attribute=st.booleans())
def test_any_unknown_element_or_attribute_is_named_with_its_line(tmp_path_factory, name, attribute):
    known = {"body", "geom", "joint", "site", "camera", "light", "frame", "inertial", "composite", "flexcomp",
             "replicate", "attach", "plugin", "freejoint", "include", "size", "type", "name", "pos", "quat",
             "rgba", "mass", "class", "group", "priority", "material", "friction", "density", "margin", "gap",
             "fromto", "axisangle", "xyaxes", "zaxis", "euler", "condim", "contype", "conaffinity", "solmix",
             "solref", "solimp", "mesh", "hfield", "fitscale", "fluidshape", "fluidcoef", "user", "shellinertia"}
    assume(name not in known)
    body = f'<geom type="sphere" size="0.1" {name}="1"/>' if attribute else GEOM + f"<{name}/>"
    path = tmp_path_factory.mktemp("mjcf") / "model.xml"
    path.write_text(_model(body))
    with pytest.raises(MjcfError) as err:
        load_model(path)
    expected = f"unknown attribute '{name}' of <geom>" if attribute else f"unknown element <{name}>"
    assert f"{path}, line 9: {expected}" in str(err.value), str(err.value)
