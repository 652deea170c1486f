"""Writes the Point MJCF models (`envs_xml/point/*.xml`) from the layouts in `.layouts`.

The XML files are committed so that a reader can open them, but they are generated: change a
layout or a constant here and run `python -m hrljax.envs.point.build_xml` (a test fails when
the committed files and this generator disagree).

Choices made for MJX speed on CPU (docs/performance.md):

* no gravity and no floor contact: the world is planar, every body moves on slide joints;
* walls are merged into maximal axis-aligned boxes, and every collision is an explicit
  `<contact><pair>` (all geoms have `contype = conaffinity = 0`), so only pairs that can
  ever touch are tested: the point against walls, block and chasm barrier, the block against
  the walls inside its reach;
* the block's travel is bounded by joint limits where the layout makes them exact (the open
  bounding box), so outer walls need no block contacts;
* the point has no yaw joint: a frictionless sphere's rotation meets no force, so its heading
  is kinematic env state (one DOF less is ~35 % faster under MJX);
* the PointPush block meets walls through sphere-box pairs only (see `build`);
* frictionless contacts (`condim = 1`); one Newton iteration with one line-search step: a
  batched and a per-env run agree to 0.2 mm after five steps (1e-8 with 4 line-search steps,
  which cost 15–25 % more; CG with 2 iterations drifted by 6 mm and was slower); Euler
  without implicit damping (`eulerdamp` off).
* PointFall's block drops into the pit on a z slide joint. A mocap parent would save that DOF,
  but MJX 3.3.3 does not move a mocap body's children (measured: the child stays put).
"""

from __future__ import annotations

import pathlib

from hrljax.envs.point.layouts import LAYOUTS, Layout
from hrljax.envs.xml_gen import generate

XML_DIR = pathlib.Path(__file__).resolve().parents[3] / "envs_xml" / "point"
"""Where the generated files live."""

TIMESTEP = 0.02
"""Physics step [s]; the env's `n_frames` substeps make one control step."""
POINT_RADIUS = 0.25
"""Radius of the point's collision sphere [m]; corridors are 1 m wide."""
POINT_MASS = 1.0
"""Mass of the point [kg]."""
POINT_KV = 50.0
"""Velocity-servo gain of the point's x/y drives [N·s/m]; kv·dt/m = 1 is dead-beat under Euler."""
POINT_FORCE = 100.0
"""Force limit of each drive [N]: enough to push the block against its damping."""
BLOCK_HALF = 0.45
"""Half side of the movable block [m] (a 0.9 m cube in a 1 m cell)."""
CORNER_RADIUS = 0.01
"""Radius of the collision spheres at wall corners that the PointPush block can reach [m]."""
BLOCK_MASS = 1.0
"""Mass of the block [kg]."""
BLOCK_DAMPING = 10.0
"""Viscous damping on the block's slides [N·s/m], standing in for floor friction."""
SOLVER = 'solver="Newton" iterations="1" ls_iterations="1"'
"""Constraint solver settings (docs/performance.md: low iterations keep MJX fast)."""


def wall_boxes(layout: Layout) -> list[tuple[int, int, int, int]]:
    """Merges wall cells into maximal rectangles.

    Returns:
      list of `(x0, y0, x1, y1)` cell index ranges, inclusive, covering every wall cell once:
      horizontal runs per row, then runs with equal extent merged across consecutive rows.
    """
    runs: list[tuple[int, int, int, int]] = []
    for y in range(layout.height):
        x = 0
        while x < layout.width:
            if layout.cell(x, y) != "1":
                x += 1
                continue
            x_end = x
            while x_end + 1 < layout.width and layout.cell(x_end + 1, y) == "1":
                x_end += 1
            runs.append((x, y, x_end, y))
            x = x_end + 1
    merged: list[tuple[int, int, int, int]] = []
    for run in runs:
        for i, box in enumerate(merged):
            if box[0] == run[0] and box[2] == run[2] and box[3] + 1 == run[1]:
                merged[i] = (box[0], box[1], box[2], run[3])
                break
        else:
            merged.append(run)
    return merged


def block_limits(layout: Layout) -> dict[str, tuple[float, float]]:
    """Slide-joint ranges [m] of the block, relative to its start cell's centre.

    `"xy"`: the bounding box of the open cells, less the block's half side, so that the joint
    limit stops the block exactly where an outer wall would. `"y"`: [0, 1] — pushed up by at
    most one cell (into the chasm), as in the public PointFall code (docs/studies/hrl.md).
    """
    bx, by = layout.block_cell
    if layout.block_axes == "y":
        return {"y": (0.0, 1.0)}
    open_cells = [c for c in ((x, y) for x in range(layout.width) for y in range(layout.height))
                  if layout.cell(*c) != "1"]
    xs = [c[0] for c in open_cells]
    ys = [c[1] for c in open_cells]
    lo_x, hi_x = min(xs) + BLOCK_HALF, max(xs) + 1 - BLOCK_HALF
    lo_y, hi_y = min(ys) + BLOCK_HALF, max(ys) + 1 - BLOCK_HALF
    cx, cy = bx + 0.5, by + 0.5
    return {"x": (lo_x - cx, hi_x - cx), "y": (lo_y - cy, hi_y - cy)}


def _overlaps(box: tuple[int, int, int, int], lo: tuple[float, float], hi: tuple[float, float]) -> bool:
    """Whether wall rectangle `box` (cell ranges) overlaps the open region `[lo, hi]` [m]."""
    x0, y0, x1, y1 = box
    return x0 < hi[0] and x1 + 1 > lo[0] and y0 < hi[1] and y1 + 1 > lo[1]


def _corners_inside(walls, lo, hi) -> list[tuple[float, float]]:
    """Distinct corners [m] of the wall rectangles that lie strictly inside `(lo, hi)`."""
    corners = []
    for x0, y0, x1, y1 in walls:
        for cx in (x0, x1 + 1):
            for cy in (y0, y1 + 1):
                if lo[0] < cx < hi[0] and lo[1] < cy < hi[1] and (cx, cy) not in corners:
                    corners.append((cx, cy))
    return corners


def build(layout: Layout) -> str:
    """The MJCF text of one Point layout."""
    walls = wall_boxes(layout)
    geoms = [f'    <geom name="wall{i}" class="wall" pos="{(x0 + x1 + 1) / 2:g} {(y0 + y1 + 1) / 2:g} 0.5" '
             f'size="{(x1 - x0 + 1) / 2:g} {(y1 - y0 + 1) / 2:g} 0.5"/>' for i, (x0, y0, x1, y1) in enumerate(walls)]
    pairs = [f'    <pair geom1="point" geom2="wall{i}"/>' for i in range(len(walls))]
    bodies = _point_body(layout)
    if layout.block_cell is not None:
        _add_block(layout, walls, geoms, bodies, pairs)
    if layout.chasm is not None:
        _add_chasm(layout, geoms, bodies, pairs)
    return _document(layout, geoms, bodies, pairs)


def _point_body(layout: Layout) -> list[str]:
    """The point: a sphere on x and y slides at the layout's start."""
    x0, y0, _ = layout.start
    return [
        f'    <body name="point" pos="{x0:g} {y0:g} 0.5">',
        '      <joint name="point_x" type="slide" axis="1 0 0"/>',
        '      <joint name="point_y" type="slide" axis="0 1 0"/>',
        f'      <geom name="point" type="sphere" size="{POINT_RADIUS:g}" mass="{POINT_MASS:g}" rgba="0.85 0.35 0.1 1"/>',
        '    </body>',
    ]


def _add_block(layout: Layout, walls, geoms: list[str], bodies: list[str], pairs: list[str]) -> None:
    """Appends the movable block (its limited slides, a z slide over a chasm) and its contacts:
    with the point, and for a block that slides in x and y, with the walls in its reach."""
    bx, by = layout.block_cell
    limits = block_limits(layout)
    bodies.append(f'    <body name="block" pos="{bx + 0.5:g} {by + 0.5:g} 0.5">')
    for axis in layout.block_axes:
        lo, hi = limits[axis]
        vec = "1 0 0" if axis == "x" else "0 1 0"
        bodies.append(
            f'      <joint name="block_{axis}" type="slide" axis="{vec}" limited="true" '
            f'range="{lo:g} {hi:g}" damping="{BLOCK_DAMPING:g}"/>'
        )
    if layout.chasm is not None:
        # Dropped into the chasm by the env (a kinematic event), never driven.
        bodies.append('      <joint name="block_z" type="slide" axis="0 0 1"/>')
    bodies.append(
        f'      <geom name="block" type="box" size="{BLOCK_HALF:g} {BLOCK_HALF:g} 0.5" '
        f'mass="{BLOCK_MASS:g}" rgba="0.55 0.35 0.2 1"/>'
    )
    bodies.append('    </body>')
    pairs.append('    <pair geom1="point" geom2="block"/>')
    if layout.block_axes != "xy":
        return
    lo = (bx + 0.5 + limits["x"][0] - BLOCK_HALF, by + 0.5 + limits["y"][0] - BLOCK_HALF)
    hi = (bx + 0.5 + limits["x"][1] + BLOCK_HALF, by + 0.5 + limits["y"][1] + BLOCK_HALF)
    # Block against walls without box-box tests (MJX's slowest primitive pair), exactly
    # for an axis-aligned box that only translates: its inscribed sphere stops every face
    # contact whose wall face spans the block's centre line, and a thin sphere at each
    # wall corner inside the block's reach stops the block box where it straddles a
    # wall's end. Both are cheap sphere-box pairs.
    bodies.insert(-1, f'      <geom name="block_core" class="proxy" size="{BLOCK_HALF:g}"/>')
    for i, box in enumerate(walls):
        if _overlaps(box, lo, hi):
            pairs.append(f'    <pair geom1="block_core" geom2="wall{i}"/>')
    for k, (cx, cy) in enumerate(_corners_inside(walls, lo, hi)):
        geoms.append(f'    <geom name="corner{k}" class="proxy" pos="{cx:g} {cy:g} 0.5" size="{CORNER_RADIUS:g}"/>')
        pairs.append(f'    <pair geom1="block" geom2="corner{k}"/>')


def _add_chasm(layout: Layout, geoms: list[str], bodies: list[str], pairs: list[str]) -> None:
    """Appends the chasm: a dark floor patch and a mocap barrier that keeps the point out."""
    cx, cy = layout.chasm
    geoms.append(f'    <geom name="chasm_floor" class="visual" type="box" pos="{cx + 0.5:g} {cy + 0.5:g} -0.49" '
                 'size="0.5 0.5 0.01" rgba="0.05 0.05 0.1 1"/>')
    bodies.append(f'    <body name="chasm_barrier" mocap="true" pos="{cx + 0.5:g} {cy + 0.5:g} 0.5">')
    bodies.append('      <geom name="chasm_barrier" type="box" size="0.5 0.5 0.5" rgba="0.1 0.1 0.3 0.25"/>')
    bodies.append('    </body>')
    pairs.append('    <pair geom1="point" geom2="chasm_barrier"/>')


def _document(layout: Layout, geoms: list[str], bodies: list[str], pairs: list[str]) -> str:
    """The whole MJCF file around a layout's world geoms, bodies and contact pairs."""
    gx, gy = layout.goal_cell
    lines = [
        "<!-- Generated by `python -m hrljax.envs.point.build_xml` from hrljax/envs/point/layouts.py. -->",
        f'<mujoco model="{layout.name}">',
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{TIMESTEP:g}" gravity="0 0 0" {SOLVER}>',
        '    <flag eulerdamp="disable"/>',
        '  </option>',
        '  <default>',
        '    <geom contype="0" conaffinity="0" condim="1"/>',
        '    <default class="wall"><geom type="box" rgba="0.5 0.5 0.55 1"/></default>',
        '    <default class="visual"><geom contype="0" conaffinity="0" density="0" group="1"/></default>',
        '    <default class="proxy"><geom type="sphere" density="0" group="3" rgba="0.8 0.2 0.2 0.3"/></default>',
        '  </default>',
        '  <visual><global offwidth="640" offheight="480"/></visual>',
        '  <worldbody>',
        '    <light pos="0 0 8" dir="0 0 -1" directional="true"/>',
        f'    <geom name="floor" class="visual" type="plane" pos="{layout.width / 2:g} {layout.height / 2:g} 0" '
        f'size="{layout.width / 2:g} {layout.height / 2:g} 0.1" rgba="0.9 0.9 0.85 1"/>',
        f'    <geom name="goal" class="visual" type="box" pos="{gx + 0.5:g} {gy + 0.5:g} 0.01" size="0.5 0.5 0.01" rgba="0.2 0.8 0.3 0.6"/>',
        f'    <camera name="top" pos="{layout.width / 2:g} {layout.height / 2:g} {max(layout.width, layout.height) * 1.6:g}" xyaxes="1 0 0 0 1 0"/>',
        *geoms,
        *bodies,
        '  </worldbody>',
        '  <actuator>',
        f'    <velocity name="drive_x" joint="point_x" kv="{POINT_KV:g}" forcerange="{-POINT_FORCE:g} {POINT_FORCE:g}"/>',
        f'    <velocity name="drive_y" joint="point_y" kv="{POINT_KV:g}" forcerange="{-POINT_FORCE:g} {POINT_FORCE:g}"/>',
        '  </actuator>',
        '  <contact>',
        *pairs,
        '  </contact>',
        '</mujoco>',
        '',
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Writes (or with `--check` compares) every layout's XML; returns a process exit code."""
    files = {XML_DIR / f"{layout.name}.xml": build(layout) for layout in LAYOUTS.values()}
    return generate(files, argv, __doc__.splitlines()[0])


if __name__ == "__main__":
    raise SystemExit(main())
