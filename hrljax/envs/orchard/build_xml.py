"""Writes the orchard MJCF model (`envs_xml/orchard/orchard.xml`) from the constants below.

The XML file is committed so that a reader can open it, but it is generated: change a constant
here and run `make xml` (a test fails when the committed file and this generator disagree).
The env (`hrljax.envs.orchard.orchard`) reads every dimension it needs from this module,
so the geometry lives in one place.

What is in the model:

* **the robot**: a mobile platform on three joints (slide x, slide y, hinge yaw: planar and
  holonomic in the joints, driven as a differential-drive base by the env) carrying a 6-DOF arm
  (`j1` base yaw, `j2` shoulder pitch, `j3` elbow pitch, `j4` wrist roll, `j5` wrist
  pitch, `j6` flange roll) with joint limits; every joint has a velocity actuator with a force
  limit. Links are capsules; the end-effector is the site `ee`.
* **the orchard**: `N_TREES` trunks (vertical capsules with a visual canopy),
  `N_HUMANS` human workers (vertical capsules), `N_CRATES` crates (boxes) and
  `N_APPLES` fallen apples (visual spheres). All are **mocap bodies**, so the env places
  them from the reset key and moves the humans every step without recompiling (docs/performance.md: model
  fields are compile-time constants, `mocap_pos` is data). MJX 3.3.3 does not move a mocap
  body's children, so each mocap body carries its geoms directly.

Choices made for MJX speed on CPU (docs/performance.md):

* no gravity: the base is planar, and the arm's joint servos are taken to compensate gravity (as
  on a velocity-controlled industrial arm), which is exactly what zero gravity gives;
* only the platform meets obstacles in MuJoCo: every geom has `contype = conaffinity = 0` and the
  `N_TREES` + `N_HUMANS` + `N_CRATES` explicit `<contact><pair>` entries put
  the platform's vertical capsule against each obstacle (capsule–capsule and capsule–box), so the
  platform is stopped by trunks, people and crates; links 2–6 also meet the floor
  (capsule–plane), so the arm cannot reach below the ground. The arm's "sensitive skin" is exact geometry
  computed by the env (segment-to-capsule and segment-to-box distances, see
  `hrljax.envs.geometry`): the arm is sensed and penalised when it touches, not
  pushed back — 6 links × 10 obstacles as MuJoCo pairs would make each step several times
  slower;
* frictionless contacts (`condim = 1`), one Newton iteration and two line-search steps,
  Euler without implicit damping. Velocity servo gains are set so that `kv · dt / inertia ≤ 1`
  (dead-beat or slower under explicit Euler), with joint armature making the arm's inertia
  predictable.
"""

from __future__ import annotations

import pathlib

from hrljax.envs.xml_gen import generate

XML_PATH = pathlib.Path(__file__).resolve().parents[3] / "envs_xml" / "orchard" / "orchard.xml"
"""Where the generated file lives."""

TIMESTEP = 0.02
"""Physics step [s]; the env's `n_frames` substeps make one control step."""

# -- the platform ---------------------------------------------------------------------------
BASE_RADIUS = 0.35
"""Radius of the platform's collision capsule (vertical axis) [m]."""
BASE_HALF = (0.34, 0.26, 0.1)
"""Half sizes of the platform's visual box [m]."""
BASE_TOP = 0.32
"""Height of the platform's top, where the arm is mounted [m]."""
BASE_MASS = 20.0
"""Platform mass [kg]."""
BASE_KV = 500.0
"""Velocity-servo gain of the x/y drives [N·s/m] (kv·dt/m = 0.5)."""
BASE_FORCE = 300.0
"""Force limit of each x/y drive [N]."""
BASE_YAW_KV = 30.0
"""Velocity-servo gain of the yaw drive [N·m·s/rad]."""
BASE_YAW_ARMATURE = 1.0
"""Armature of the yaw joint [kg·m²]."""

# -- the arm (lengths along each link's local x in the zero pose: straight out in front) ------
ARM_MOUNT = (0.15, 0.0)
"""Arm base position on the platform (x forward, y left) [m]."""
LINKS = (
    # name, joint axis (local), link vector to the next joint [m], capsule radius [m], range [rad]
    ("j1", (0, 0, 1), (0.0, 0.0, 0.15), 0.06, (-3.1416, 3.1416)),
    ("j2", (0, 1, 0), (0.45, 0.0, 0.0), 0.05, (-1.5708, 1.5708)),
    ("j3", (0, 1, 0), (0.40, 0.0, 0.0), 0.045, (-2.6, 2.6)),
    ("j4", (1, 0, 0), (0.08, 0.0, 0.0), 0.04, (-3.1416, 3.1416)),
    ("j5", (0, 1, 0), (0.08, 0.0, 0.0), 0.04, (-2.0, 2.0)),
    ("j6", (1, 0, 0), (0.10, 0.0, 0.0), 0.03, (-3.1416, 3.1416)),
)
"""The six arm joints, each moving the capsule from its origin to the next joint's origin; the
end-effector site `ee` sits at the end of the last link (reach ≈ 1.1 m from the shoulder)."""
ARM_ARMATURE = 0.05
"""Joint armature of every arm joint [kg·m²]."""
ARM_KV = 2.5
"""Velocity-servo gain of every arm joint [N·m·s/rad] (kv·dt/armature = 1)."""
ARM_FORCE = 20.0
"""Torque limit of every arm joint [N·m]."""
LINK_MASS = 0.3
"""Mass of each arm link [kg] (small against the armature)."""
EE_RADIUS = 0.03
"""Radius of the end-effector ball [m]."""

# -- the orchard ----------------------------------------------------------------------------
N_TREES = 6
"""Trunks: two rows of three."""
TRUNK_RADIUS = 0.12
"""Trunk capsule radius [m]."""
TRUNK_HEIGHT = 1.2
"""Trunk height [m] (the capsule's axis runs from 0 to this)."""
CANOPY_RADIUS = 0.8
"""Visual canopy sphere radius [m] (no collisions)."""
N_HUMANS = 2
"""Human workers walking along the rows."""
HUMAN_RADIUS = 0.22
"""Human capsule radius [m]."""
HUMAN_HEIGHT = 1.5
"""Human capsule axis top [m] (bottom at the radius)."""
N_CRATES = 2
"""Crates (apple bins) on the ground."""
CRATE_HALF = (0.25, 0.2, 0.15)
"""Crate half sizes [m]."""
N_APPLES = 5
"""Fallen apples per episode."""
APPLE_RADIUS = 0.04
"""Apple radius [m]; apples lie on the ground (centre at this height)."""

SOLVER = 'solver="Newton" iterations="1" ls_iterations="2"'
"""Constraint solver settings (docs/performance.md: low iterations keep MJX fast)."""


def _f(x) -> str:
    return " ".join(f"{float(v):.6g}" for v in x)


def build() -> str:
    """The orchard MJCF as a string."""
    lines = _header() + _robot() + _mocap_bodies() + ["  </worldbody>"] + _contacts() + _actuators() + ["</mujoco>"]
    return "\n".join(lines) + "\n"


def _header() -> list[str]:
    """From the comment line to the opening `<worldbody>` with its light, floor and camera."""
    return [
        "<!-- Generated by hrljax/envs/orchard/build_xml.py (make xml); do not edit by hand. -->",
        '<mujoco model="orchard">',
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{TIMESTEP}" gravity="0 0 0" integrator="Euler" {SOLVER} cone="pyramidal">',
        '    <flag eulerdamp="disable"/>',
        "  </option>",
        "  <visual><global offwidth=\"640\" offheight=\"480\"/><quality shadowsize=\"1024\"/></visual>",
        "  <default>",
        '    <geom contype="0" conaffinity="0" condim="1"/>',
        "  </default>",
        "  <asset>",
        '    <texture name="grass" type="2d" builtin="checker" rgb1="0.33 0.5 0.22" rgb2="0.3 0.46 0.2" '
        'width="256" height="256"/>',
        '    <material name="grass" texture="grass" texrepeat="12 12"/>',
        "  </asset>",
        "  <worldbody>",
        '    <light pos="2 -3 6" dir="0 0.4 -1" directional="true"/>',
        '    <geom name="floor" type="plane" size="12 12 0.1" material="grass"/>',
        '    <camera name="overview" pos="4 -4 8" xyaxes="1 0 0 0 0.894 0.447"/>',
    ]


def _robot() -> list[str]:
    """The mobile base (x, y and yaw joints, its collider, body and wheels) with the arm's chain
    of links nested on it, ending in the `ee` site."""
    lines = [
        '    <body name="base" pos="0 0 0">',
        '      <joint name="base_x" type="slide" axis="1 0 0"/>',
        '      <joint name="base_y" type="slide" axis="0 1 0"/>',
        f'      <joint name="base_yaw" type="hinge" axis="0 0 1" armature="{BASE_YAW_ARMATURE}"/>',
        f'      <geom name="base_collider" type="capsule" fromto="0 0 0.15 0 0 {BASE_TOP - 0.02}" '
        f'size="{BASE_RADIUS}" mass="{BASE_MASS}" rgba="0 0 0 0" group="3"/>',
        f'      <geom name="base_body" type="box" pos="0 0 {BASE_TOP - BASE_HALF[2]}" size="{_f(BASE_HALF)}" '
        'mass="0" rgba="0.92 0.92 0.9 1"/>',
    ]
    for sx in (-1, 1):
        for sy in (-1, 1):
            lines.append(f'      <geom type="sphere" pos="{0.22 * sx} {0.27 * sy} 0.1" size="0.1" mass="0" '
                         'rgba="0.15 0.3 0.75 1"/>')
    lines.append('      <camera name="follow" pos="-2.2 -1.6 2.0" xyaxes="0.6 -0.8 0 0.35 0.26 0.9"/>')
    indent = "      "
    pos = (ARM_MOUNT[0], ARM_MOUNT[1], BASE_TOP)
    for i, (name, axis, vec, radius, rng) in enumerate(LINKS):
        lines.append(f'{indent}<body name="link{i + 1}" pos="{_f(pos)}">')
        lines.append(f'{indent}  <joint name="{name}" type="hinge" axis="{_f(axis)}" range="{_f(rng)}" '
                     f'armature="{ARM_ARMATURE}"/>')
        lines.append(f'{indent}  <geom name="link{i + 1}" type="capsule" fromto="0 0 0 {_f(vec)}" size="{radius}" '
                     f'mass="{LINK_MASS}" rgba="{0.95 - 0.05 * i} 0.55 0.1 1"/>')
        pos = vec
        indent += "  "
    lines.append(f'{indent}<site name="ee" pos="{_f(pos)}" size="{EE_RADIUS}" rgba="0.2 0.2 0.2 1"/>')
    for _ in LINKS:
        indent = indent[:-2]
        lines.append(f"{indent}</body>")
    lines.append("    </body>")
    return lines


def _mocap_bodies() -> list[str]:
    """The trees, humans, crates and apples: mocap bodies parked in rows, placed by the env."""
    lines = []
    for i in range(N_TREES):
        lines += [
            f'    <body name="tree{i}" mocap="true" pos="{2 * i} 5 0">',
            f'      <geom name="trunk{i}" type="capsule" fromto="0 0 0 0 0 {TRUNK_HEIGHT}" size="{TRUNK_RADIUS}" '
            'rgba="0.42 0.27 0.14 1"/>',
            f'      <geom type="sphere" pos="0 0 {TRUNK_HEIGHT + CANOPY_RADIUS * 0.6}" size="{CANOPY_RADIUS}" '
            'rgba="0.2 0.55 0.2 0.45"/>',
            "    </body>",
        ]
    for i in range(N_HUMANS):
        lines += [
            f'    <body name="human{i}" mocap="true" pos="{2 * i} -5 0">',
            f'      <geom name="human{i}" type="capsule" fromto="0 0 {HUMAN_RADIUS} 0 0 {HUMAN_HEIGHT}" '
            f'size="{HUMAN_RADIUS}" rgba="0.25 0.35 0.75 1"/>',
            f'      <geom type="sphere" pos="0 0 {HUMAN_HEIGHT + 0.3}" size="0.12" rgba="0.95 0.8 0.65 1"/>',
            "    </body>",
        ]
    for i in range(N_CRATES):
        lines += [
            f'    <body name="crate{i}" mocap="true" pos="{2 * i} -7 {CRATE_HALF[2]}">',
            f'      <geom name="crate{i}" type="box" size="{_f(CRATE_HALF)}" rgba="0.7 0.55 0.3 1"/>',
            "    </body>",
        ]
    for i in range(N_APPLES):
        lines += [
            f'    <body name="apple{i}" mocap="true" pos="{i} -9 {APPLE_RADIUS}">',
            f'      <geom name="apple{i}" type="sphere" size="{APPLE_RADIUS}" rgba="0.85 0.1 0.1 1"/>',
            "    </body>",
        ]
    return lines


def _contacts() -> list[str]:
    """The explicit contact pairs: the base against every obstacle, the outer links against the floor."""
    obstacles = ([f"trunk{i}" for i in range(N_TREES)] + [f"human{i}" for i in range(N_HUMANS)]
                 + [f"crate{i}" for i in range(N_CRATES)])
    lines = ["  <contact>"]
    lines += [f'    <pair geom1="base_collider" geom2="{geom}" condim="1" solref="0.04 1"/>' for geom in obstacles]
    lines += [f'    <pair geom1="link{i}" geom2="floor" condim="1"/>' for i in range(2, len(LINKS) + 1)]
    return lines + ["  </contact>"]


def _actuators() -> list[str]:
    """Velocity servos on the base's three joints and on every arm joint."""
    lines = [
        "  <actuator>",
        f'    <velocity name="base_x" joint="base_x" kv="{BASE_KV}" forcerange="{-BASE_FORCE} {BASE_FORCE}"/>',
        f'    <velocity name="base_y" joint="base_y" kv="{BASE_KV}" forcerange="{-BASE_FORCE} {BASE_FORCE}"/>',
        f'    <velocity name="base_yaw" joint="base_yaw" kv="{BASE_YAW_KV}" forcerange="-200 200"/>',
    ]
    lines += [f'    <velocity name="{name}" joint="{name}" kv="{ARM_KV}" forcerange="{-ARM_FORCE} {ARM_FORCE}"/>'
              for name, *_ in LINKS]
    return lines + ["  </actuator>"]


def main(argv=None) -> int:
    """Writes (or with `--check` compares) the XML file; returns a process exit code."""
    return generate({XML_PATH: build()}, argv, __doc__.splitlines()[0])


if __name__ == "__main__":
    raise SystemExit(main())
