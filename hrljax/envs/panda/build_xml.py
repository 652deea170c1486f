"""Writes the Franka Panda MJCF model (`envs_xml/panda/panda.xml`) from the constants below.

Generated, like the orchard's: change a constant here and run `make xml` (a test fails when the
committed file and this generator disagree). The env (`hrljax.envs.panda.panda`) reads every
dimension it needs from this module, so the geometry lives in one place.

**Kinematics** (docs/studies/panda.md): Franka's published modified (Craig) Denavit–Hartenberg parameters
`DH`. Row `i` maps frame `i−1` to frame `i` by `Rx(α_i) · Tx(a_i) · Rz(θ_i) ·
Tz(d_i)`. Because `Rz` and `Tz` commute, body `i` sits at `pos = (a_i, 0, 0) + Rx(α_i) ·
(0, 0, d_i)` with `quat = Rx(α_i)` in its parent, and its hinge turns about its local z
through its origin: MuJoCo's body frames *are* the DH frames (`tests/envs/test_panda.py`
checks this against a DH chain to 1e-6 m). The flange is `d = 0.107` along frame 7's z; the
hand is fixed to it turned by −π/4 about z (as on the real robot), and the end-effector site
`ee` is the tool centre point `TCP_OFFSET` below the flange.

**Collision geometry**: each link is covered by capsules along the DH skeleton (the segments
from a frame's origin to the next frame's origin, in the body that holds them rigidly) with the
radii of `CAPSULES`, plus the base and the hand's two capsules of Franka's own collision
model. They are visual and sensed only: the env computes `d_min`, the exact distance from
every capsule to the obstacle box (`hrljax.envs.geometry`), so the obstacle is never
pushed by MuJoCo. The model has **no contacts**: measured here, capsule–table pairs against the stiff velocity servos made the joints
overshoot their speed limits up to 13× (the servo drives the hand into the table and the
one-iteration solver pushes back hard). The env instead counts a capsule below the table top as
a collision (`metrics["table"]`).

**Actuation**: a velocity servo per joint whose command range is that joint's published
velocity limit (`VELOCITY_LIMITS`), joint ranges from `JOINT_LIMITS` (declared; the env
holds them by limiting its commands, and the model's limit constraints are off: `FLAGS`). No gravity (the
robot's own controller compensates it, as on the real Panda in velocity mode). Joints carry an
armature that dominates their inertia and the `implicitfast` integrator treats the servos'
damping implicitly, so a stiff gain (`SERVO_GAIN`) tracks the command in one physics step
and the joint speed stays within the command range.

**Markers**: the target (a sphere) and the obstacle (a box, `OBSTACLE_HALF`) are mocap
bodies with non-colliding geoms, placed by the env every step (docs/performance.md: `mocap_pos` is data, so
moving them recompiles nothing).
"""

from __future__ import annotations

import math
import pathlib

import numpy as np

from hrljax.envs.xml_gen import generate

XML_PATH = pathlib.Path(__file__).resolve().parents[3] / "envs_xml" / "panda" / "panda.xml"
"""Where the generated file lives."""

TIMESTEP = 0.025
"""Physics step [s]; the env's 2 substeps make the study's 50 ms control step."""

DH = (
    # a [m], d [m], alpha [rad]  (Franka's modified DH, joints 1-7)
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -math.pi / 2),
    (0.0, 0.316, math.pi / 2),
    (0.0825, 0.0, math.pi / 2),
    (-0.0825, 0.384, -math.pi / 2),
    (0.0, 0.0, math.pi / 2),
    (0.088, 0.0, math.pi / 2),
)
"""Modified DH parameters `(a, d, α)` of joints 1–7 (docs/studies/panda.md)."""
FLANGE_D = 0.107
"""The flange's offset along frame 7's z [m]."""
HAND_YAW = -math.pi / 4
"""The hand's rotation about the flange's z [rad]."""
TCP_OFFSET = 0.1034
"""Tool centre point (between the fingertips) below the flange, along its z [m]: the `ee` site."""
JOINT_LIMITS = ((-2.8973, 2.8973), (-1.7628, 1.7628), (-2.8973, 2.8973), (-3.0718, -0.0698),
                (-2.8973, 2.8973), (-0.0175, 3.7525), (-2.8973, 2.8973))
"""Joint ranges [rad] (docs/studies/panda.md)."""
VELOCITY_LIMITS = (2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61)
"""Joint speed limits [rad/s] (docs/studies/panda.md): the velocity servos' command range."""
READY = (0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4)
"""Franka's "ready" pose [rad]: the joint configuration at every reset."""

CAPSULES = (
    # body, from, to (body frame) [m], radius [m]
    ("world", (0.0, 0.0, 0.06), (0.0, 0.0, 0.333), 0.08),  # link 0 + link 1 (symmetric about z1)
    ("link2", (0.0, 0.0, 0.0), (0.0, -0.316, 0.0), 0.065),  # upper arm
    ("link3", (0.0, 0.0, 0.0), (0.0825, 0.0, 0.0), 0.06),  # elbow
    ("link4", (0.0, 0.0, 0.0), (-0.0825, 0.0, 0.0), 0.06),
    ("link4", (-0.0825, 0.0, 0.0), (-0.0825, 0.384, 0.0), 0.055),  # forearm (on joint 5's axis)
    ("link6", (0.0, 0.0, 0.0), (0.088, 0.0, 0.0), 0.05),  # wrist
    ("link7", (0.0, 0.0, 0.0), (0.0, 0.0, FLANGE_D), 0.045),  # flange
    ("hand", (0.0, -0.05, 0.04), (0.0, 0.05, 0.04), 0.04),  # hand body, across the fingers' span
    ("hand", (0.0, -0.05, 0.10), (0.0, 0.05, 0.10), 0.02),  # fingers, at the fingertips
)
"""The robot's collision capsules; `d_min` is measured from all of them. The hand's two are
Franka's own collision capsules of the hand (`franka_description`, `franka_hand.xacro`:
centres z = 0.04 and 0.10 m in the hand frame, along its y, cylinder length 0.1 m, radii 0.04
and 0.02 m). An earlier model's hand was one capsule of radius 0.035 m spanning ±0.085 m at
z = 0.06 m, plus one along the fingers: 3 cm wider on either side than Franka's, and the part of
the arm most Panda collisions were measured on (experiments/README.md)."""
ARMATURE = 0.1
"""Joint armature [kg·m²] (dominates the light links' inertia)."""
LINK_MASS = 0.05
"""Mass of every capsule [kg]: light, so the joints respond like their armature."""
SERVO_GAIN = 400.0
"""Velocity-servo gain kv [N·m·s/rad]: with implicit damping, `kv · dt / armature = 100` makes a
joint reach its commanded velocity within 1 % in one physics step, never overshooting it."""

OBSTACLE_HALF = (0.05, 0.05, 0.1)
"""Half sizes of the obstacle box [m]."""
TARGET_RADIUS = 0.02
"""Radius of the target marker [m] (visual only)."""

SOLVER = 'solver="CG" iterations="1" ls_iterations="2"'
"""Constraint solver settings (docs/performance.md: low iterations keep MJX fast). The model has no
constraints at all (no contacts, and the joint-limit constraints are off: `FLAGS`), so these
matter only to a user who turns either back on."""
FLAGS = 'eulerdamp="disable" limit="disable"'
"""`<option><flag>`: no Euler damping (the integrator is `implicitfast`), and **no joint-limit
constraints**. The joint ranges stay declared (`jnt_range`); what holds them is the env's
command limit (`hrljax.envs.panda.PandaEnv`: each joint's command is cut so that it stops at
its range within one control step, as the robot's own controller does). Measured on 256 envs ×
600 steps of bang-bang actions driving the joints into their ranges (2 CPU cores): the largest
excursion past a range was 2.6 mrad with the limit constraints on and the same 2.6 mrad with them
off (the servo's lag, which the one-iteration solver did not correct either), while with them on
the limit impulse threw joints to 1.10× their speed limit (1.004× off). The constraints cost 25 %
of an MJX env step (9.0–10.1 → 7.5–7.6 ms per 1024-env step) and 4 % of a C one."""


def _f(x) -> str:
    return " ".join(f"{float(v):.6g}" for v in x)


def body_frame(i: int) -> tuple[np.ndarray, np.ndarray]:
    """`(pos [3], quat [4] wxyz)` of DH frame `i + 1` in frame `i` at θ = 0 (module docstring)."""
    a, d, alpha = DH[i]
    pos = np.array([a, -math.sin(alpha) * d, math.cos(alpha) * d])
    quat = np.array([math.cos(alpha / 2), math.sin(alpha / 2), 0.0, 0.0])
    return pos, quat


def _capsule(i: int, body: str, a, b, r: float, indent: str) -> str:
    rgba = "0.95 0.95 0.95 1" if body != "hand" else "0.25 0.25 0.25 1"
    mass = 0.0 if body == "world" else LINK_MASS
    return (f'{indent}<geom name="cap{i}" type="capsule" fromto="{_f(a)} {_f(b)}" size="{r}" mass="{mass}" '
            f'rgba="{rgba}"/>')


def build() -> str:
    """The Panda MJCF as a string."""
    lines = _header() + _arm() + _markers() + ["  </worldbody>"] + _actuators() + ["</mujoco>"]
    return "\n".join(lines) + "\n"


def _header() -> list[str]:
    """From the comment line to the opening `<worldbody>` with its light, table and cameras."""
    return [
        "<!-- Generated by hrljax/envs/panda/build_xml.py (make xml); do not edit by hand. -->",
        '<mujoco model="panda">',
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{TIMESTEP}" gravity="0 0 0" integrator="implicitfast" {SOLVER} cone="pyramidal">',
        f'    <flag {FLAGS}/>',
        "  </option>",
        '  <visual><global offwidth="640" offheight="480"/><quality shadowsize="1024"/></visual>',
        "  <default>",
        '    <geom contype="0" conaffinity="0"/>',
        "  </default>",
        "  <asset>",
        '    <texture name="table" type="2d" builtin="checker" rgb1="0.55 0.5 0.45" rgb2="0.5 0.46 0.41" '
        'width="256" height="256"/>',
        '    <material name="table" texture="table" texrepeat="8 8"/>',
        "  </asset>",
        "  <worldbody>",
        '    <light pos="0.5 -1 2.5" dir="-0.2 0.4 -1" directional="true"/>',
        '    <geom name="table" type="plane" size="1.5 1.5 0.1" material="table"/>',
        '    <camera name="side" pos="0.45 -1.5 0.75" xyaxes="1 0 0 0 0.3 0.954"/>',
        '    <camera name="front" pos="1.7 0 0.9" xyaxes="0 1 0 -0.4 0 0.917"/>',
    ]


def _arm() -> list[str]:
    """The base capsule, then the seven links nested along the DH chain (each with its hinge and
    capsules) and the hand with the `ee` site."""
    lines = [_capsule(0, "world", *CAPSULES[0][1:], "    ")]
    indent = "    "
    for j in range(7):
        pos, quat = body_frame(j)
        lines.append(f'{indent}<body name="link{j + 1}" pos="{_f(pos)}" quat="{_f(quat)}">')
        indent += "  "
        lo, hi = JOINT_LIMITS[j]
        lines.append(f'{indent}<joint name="joint{j + 1}" type="hinge" axis="0 0 1" range="{lo} {hi}" '
                     f'armature="{ARMATURE}"/>')
        own = [(i, c) for i, c in enumerate(CAPSULES) if c[0] == f"link{j + 1}"]
        for i, (body, a, b, r) in own:
            lines.append(_capsule(i, body, a, b, r, indent))
        if not own:  # links 1 and 5 lie on their own joint axes, covered by a neighbour's capsule
            lines.append(f'{indent}<geom type="sphere" size="0.01" mass="{LINK_MASS}" rgba="0 0 0 0"/>')
    c, s = math.cos(HAND_YAW / 2), math.sin(HAND_YAW / 2)
    lines.append(f'{indent}<body name="hand" pos="0 0 {FLANGE_D}" quat="{c:.6g} 0 0 {s:.6g}">')
    for i, (body, a, b, r) in enumerate(CAPSULES):
        if body == "hand":
            lines.append(_capsule(i, body, a, b, r, indent + "  "))
    lines.append(f'{indent}  <site name="ee" pos="0 0 {TCP_OFFSET}" size="0.01" rgba="0.9 0.2 0.2 1"/>')
    lines.append(f"{indent}</body>")
    for _ in range(7):
        indent = indent[:-2]
        lines.append(f"{indent}</body>")
    return lines


def _markers() -> list[str]:
    """The target and the obstacle: mocap bodies the env places."""
    return [
        '    <body name="target" mocap="true" pos="0.5 0 0.3">',
        f'      <geom name="target" type="sphere" size="{TARGET_RADIUS}" rgba="0.1 0.8 0.2 1"/>',
        "    </body>",
        '    <body name="obstacle" mocap="true" pos="0.5 0.3 0.3">',
        f'      <geom name="obstacle" type="box" size="{_f(OBSTACLE_HALF)}" rgba="0.85 0.2 0.15 0.85"/>',
        "    </body>",
    ]


def _actuators() -> list[str]:
    """A velocity servo per joint, its control range the joint's speed limit."""
    lines = ["  <actuator>"]
    for j, vmax in enumerate(VELOCITY_LIMITS):
        lines.append(f'    <velocity name="joint{j + 1}" joint="joint{j + 1}" kv="{SERVO_GAIN:.6g}" '
                     f'ctrlrange="{-vmax} {vmax}"/>')
    lines.append("  </actuator>")
    return lines


def main(argv=None) -> int:
    """Writes (or with `--check` compares) the XML file; returns a process exit code."""
    return generate({XML_PATH: build()}, argv, __doc__.splitlines()[0])


if __name__ == "__main__":
    raise SystemExit(main())
