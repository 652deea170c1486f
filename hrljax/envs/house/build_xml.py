"""Writes the house MJCF (`envs_xml/house/house.xml`) from the floor plan in `layout`.

The XML is committed so a reader can open it; it is generated: change the plan or a constant
and run `python -m hrljax.envs.house.build_xml` (a test fails when they disagree).

The robot is a TurtleBot3 Waffle-sized differential drive (the navigation study's platform;
public Waffle facts: wheel separation 0.287 m, wheel radius 0.033 m, base 0.281 × 0.306 m, top
speeds 0.26 m/s and 1.82 rad/s). It moves on two slide joints and a yaw hinge, each held at the
velocity the wheel kinematics give by a velocity servo; its wheels and lidar turret are visual.
No geom collides (`contype = conaffinity = 0`): the env tests the robot's disc against the
boxes analytically (`geometry`), which is exact for axis-aligned boxes and discs and costs
nothing next to MJX's box contacts. The lidar is 360 `rangefinder` sensors, one site per degree
at the turret (0.2 m up), cutoff 3.5 m: the MuJoCo C library evaluates them natively; the MJX env
uses the analytic cast of `geometry` instead (why: its docstring).

Furniture, door panels and walkers are mocap bodies, so a reset moves them through
`mjx.Data.mocap_pos` without recompiling. Obstacle geoms are in group 1 (what the lidar and the
ground-truth map see); the robot's in group 2.
"""

from __future__ import annotations

import math
import pathlib

from hrljax.envs.house import layout as L
from hrljax.envs.xml_gen import generate

XML_DIR = pathlib.Path(__file__).resolve().parents[3] / "envs_xml" / "house"
"""Where the generated file lives."""

TIMESTEP = 0.25
"""Physics step [s] (one per control step: the servos hold an exact velocity, so Euler is exact)."""
WHEEL_SEPARATION = 0.287
"""Waffle wheel separation [m]."""
WHEEL_RADIUS = 0.033
"""Waffle wheel radius [m]."""
BASE_HALF = (0.1405, 0.153, 0.045)
"""Half sizes of the Waffle's base [m] (0.281 × 0.306 m footprint)."""
LIDAR_HEIGHT = 0.2
"""Height of the lidar's scan plane above the floor [m]."""
N_RAYS = 360
"""Lidar rays, one per degree, ray k at angle k° from the robot's heading."""
RANGE_MAX = 3.5
"""Lidar range limit [m] (the Waffle's LDS-01: 0.12–3.5 m)."""
ROBOT_MASS = 1.8
"""Robot mass [kg] (Waffle: 1.8 kg)."""
SERVO_KV = 200.0
"""Gain of the x/y/yaw velocity servos [N·s/m, N·m·s]."""


def _robot(x: float, y: float) -> list[str]:
    bx, by, bz = BASE_HALF
    out = [f'    <body name="robot" pos="{x:g} {y:g} 0">',
           '      <joint name="robot_x" type="slide" axis="1 0 0"/>',
           '      <joint name="robot_y" type="slide" axis="0 1 0"/>',
           '      <joint name="robot_yaw" type="hinge" axis="0 0 1"/>',
           f'      <geom name="base" type="box" pos="0 0 {bz + 0.01:g}" size="{bx:g} {by:g} {bz:g}" mass="{ROBOT_MASS:g}" '
           'group="2" rgba="0.2 0.2 0.25 1"/>']
    for side, sy in (("left", 1), ("right", -1)):
        out.append(f'      <geom name="wheel_{side}" type="cylinder" pos="0 {sy * WHEEL_SEPARATION / 2:g} {WHEEL_RADIUS:g}" '
                   f'zaxis="0 1 0" size="{WHEEL_RADIUS:g} 0.009" density="0" group="2" rgba="0.1 0.1 0.1 1"/>')
    out.append(f'      <geom name="lidar" type="cylinder" pos="0 0 {LIDAR_HEIGHT - 0.02:g}" size="0.035 0.02" density="0" '
               'group="2" rgba="0.1 0.4 0.9 1"/>')
    for k in range(N_RAYS):
        a = math.radians(k)
        out.append(f'      <site name="ray{k}" pos="0 0 {LIDAR_HEIGHT:g}" zaxis="{math.cos(a):.6f} {math.sin(a):.6f} 0" size="0.005"/>')
    out.append('    </body>')
    return out


def build() -> str:
    """The house MJCF text."""
    geoms = []
    for i, (cx, cy, hx, hy) in enumerate(L.wall_boxes()):
        geoms.append(f'    <geom name="wall{i}" class="obstacle" pos="{cx:g} {cy:g} {L.WALL_HEIGHT / 2:g}" '
                     f'size="{hx:g} {hy:g} {L.WALL_HEIGHT / 2:g}" rgba="0.6 0.6 0.65 1"/>')
    bodies = []
    for i, (cx, cy, hx, hy) in enumerate(L.FURNITURE):
        bodies += [f'    <body name="furniture{i}" mocap="true" pos="{cx:g} {cy:g} {L.FURNITURE_HEIGHT / 2:g}">',
                   f'      <geom name="furniture{i}" class="obstacle" size="{hx:g} {hy:g} {L.FURNITURE_HEIGHT / 2:g}" '
                   'rgba="0.55 0.38 0.22 1"/>', '    </body>']
    for i, (cx, cy, hx, hy) in enumerate(L.door_boxes()):
        bodies += [f'    <body name="door{i}" mocap="true" pos="{cx:g} {cy:g} -5">',
                   f'      <geom name="door{i}" class="obstacle" size="{hx:g} {hy:g} {L.WALL_HEIGHT / 2:g}" '
                   'rgba="0.45 0.3 0.15 1"/>', '    </body>']
    for i, ((x0, y0), _) in enumerate(L.WALKER_ROUTES):
        bodies += [f'    <body name="walker{i}" mocap="true" pos="{x0:g} {y0:g} -5">',
                   f'      <geom name="walker{i}" class="obstacle" type="cylinder" size="{L.WALKER_RADIUS:g} 0.8" '
                   'rgba="0.85 0.5 0.4 1"/>', '    </body>']
    bodies += _robot(1.0, 4.1)
    sensors = [f'    <rangefinder name="lidar{k}" site="ray{k}" cutoff="{RANGE_MAX:g}"/>' for k in range(N_RAYS)]
    lines = [
        "<!-- Generated by `python -m hrljax.envs.house.build_xml` from hrljax/envs/house/layout.py. -->",
        '<mujoco model="house">',
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{TIMESTEP:g}" gravity="0 0 0">',
        '    <flag eulerdamp="disable" contact="disable"/>',
        '  </option>',
        '  <default>',
        '    <geom contype="0" conaffinity="0"/>',
        '    <default class="obstacle"><geom type="box" group="1"/></default>',
        '  </default>',
        '  <visual><global offwidth="640" offheight="512"/></visual>',
        '  <worldbody>',
        '    <light pos="5 4 10" dir="0 0 -1" directional="true"/>',
        f'    <geom name="floor" type="plane" pos="{L.WIDTH / 2:g} {L.HEIGHT / 2:g} 0" size="{L.WIDTH / 2 + 0.5:g} '
        f'{L.HEIGHT / 2 + 0.5:g} 0.1" rgba="0.92 0.9 0.85 1"/>',
        f'    <camera name="top" pos="{L.WIDTH / 2:g} {L.HEIGHT / 2:g} 11" xyaxes="1 0 0 0 1 0"/>',
        '    <body name="goal" mocap="true" pos="0 0 0.01">',
        '      <geom name="goal" type="cylinder" size="0.15 0.005" rgba="0.2 0.8 0.3 0.8"/>',
        '    </body>',
        *geoms,
        *bodies,
        '  </worldbody>',
        '  <actuator>',
        f'    <velocity name="drive_x" joint="robot_x" kv="{SERVO_KV:g}"/>',
        f'    <velocity name="drive_y" joint="robot_y" kv="{SERVO_KV:g}"/>',
        f'    <velocity name="drive_yaw" joint="robot_yaw" kv="{SERVO_KV:g}"/>',
        '  </actuator>',
        '  <sensor>',
        *sensors,
        '  </sensor>',
        '</mujoco>',
        '',
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Writes (or with `--check` compares) the house XML; returns a process exit code."""
    return generate({XML_DIR / "house.xml": build()}, argv, __doc__.splitlines()[0])


if __name__ == "__main__":
    raise SystemExit(main())
