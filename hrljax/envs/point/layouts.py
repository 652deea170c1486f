"""The three Point layouts of the HRL adversarial study (docs/studies/hrl.md): the one place for their facts.

A layout is a grid of unit cells, written top row first, with

* `1` wall, `0` open, `r` goal cell (open), `m` movable block (open under the block).

A cell `(x, y)` with `y` pointing up is `grid[H - 1 - y][x]` and covers
`[x, x + 1] × [y, y + 1]` in metres (world units). Everything else — the MJCF geometry
(`hrljax.envs.point.build_xml`), the goal test and the observation bounds
(`hrljax.envs.point.point`) — is derived from these records.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np


@dataclasses.dataclass(frozen=True)
class Layout:
    """One Point environment's map and its declared ranges."""

    name: str
    """Registry name and MJCF file stem (`envs_xml/point/<name>.xml`)."""
    rows: tuple[str, ...]
    """The grid, top row first; characters `1 0 r m` as in the module docstring."""
    start: tuple[float, float, float]
    """Nominal start `(x0 [m], y0 [m], θ0 [rad])`; θ = 0 faces +x."""
    obs_xy_low: tuple[float, float]
    """Lower bounds of the observation's `(x − x0, y − y0)` [m] (docs/studies/hrl.md; attacks scale by them)."""
    obs_xy_high: tuple[float, float]
    """Upper bounds of the observation's `(x − x0, y − y0)` [m]."""
    goal_max: tuple[float, float] = (2.5, 2.5)
    """HIRO goal half-range `max` [m]: goal = tanh(·)·max + offset (docs/studies/hrl.md, dissertation)."""
    goal_offset: tuple[float, float] = (1.0, 1.0)
    """HIRO goal centre `offset` [m] (docs/studies/hrl.md)."""
    block_axes: str = ""
    """Which slide axes the movable block has: `"xy"` (PointPush), `"y"` (PointFall), `""`."""
    chasm: tuple[int, int] | None = None
    """Cell of the chasm the block must fill before the point can cross (PointFall only)."""

    @property
    def height(self) -> int:
        """Number of grid rows H."""
        return len(self.rows)

    @property
    def width(self) -> int:
        """Number of grid columns W."""
        return len(self.rows[0])

    def cell(self, x: int, y: int) -> str:
        """The character of cell `(x, y)` (y up)."""
        return self.rows[self.height - 1 - y][x]

    def cells(self, char: str) -> list[tuple[int, int]]:
        """All cells `(x, y)` holding `char`, in row-major order from y = 0."""
        return [
            (x, y)
            for y in range(self.height)
            for x in range(self.width)
            if self.cell(x, y) == char
        ]

    @property
    def goal_cell(self) -> tuple[int, int]:
        """The single goal cell `(x, y)`."""
        (goal,) = self.cells("r")
        return goal

    @property
    def block_cell(self) -> tuple[int, int] | None:
        """The movable block's starting cell, or None when the layout has no block."""
        blocks = self.cells("m")
        return blocks[0] if blocks else None

    def wall_mask(self) -> np.ndarray:
        """bool [W, H]: True where the cell `(x, y)` is a wall."""
        return np.array(
            [[self.cell(x, y) == "1" for y in range(self.height)] for x in range(self.width)]
        )


POINT_MAZE = Layout(
    name="point_maze",
    rows=("11111", "1r001", "11101", "10001", "11111"),
    start=(1.5, 1.5, 0.0),
    obs_xy_low=(-1.5, -1.5),
    obs_xy_high=(3.5, 3.5),
    goal_max=(2.5, 2.5),
    goal_offset=(1.0, 1.0),
)
"""U-shaped corridor: right, up, left (docs/studies/hrl.md)."""

POINT_PUSH = Layout(
    name="point_push",
    rows=("11111", "11r11", "10m01", "10011", "11111"),
    start=(2.5, 1.5, math.pi / 2),
    obs_xy_low=(-2.5, -1.5),
    obs_xy_high=(2.5, 3.5),
    goal_max=(2.5, 2.5),
    goal_offset=(0.0, 1.0),
    block_axes="xy",
)
"""The block sits right below the goal and must be pushed sideways first (docs/studies/hrl.md)."""

POINT_FALL = Layout(
    name="point_fall",
    rows=("1111", "1r01", "1101", "10m1", "1001", "1111"),
    start=(1.5, 1.5, math.pi / 2),
    obs_xy_low=(-1.5, -1.5),
    obs_xy_high=(2.5, 4.5),
    goal_max=(2.0, 3.0),
    goal_offset=(0.5, 1.5),
    block_axes="y",
    chasm=(2, 3),
)
"""The block must be pushed up into the chasm at (2, 3) to bridge it (docs/studies/hrl.md)."""

LAYOUTS: dict[str, Layout] = {lay.name: lay for lay in (POINT_MAZE, POINT_PUSH, POINT_FALL)}
"""All Point layouts by registry name."""
