"""The house floor plan: walls, doorways with door panels, furniture and walkers, in metres.

A 10 m × 8 m single-storey house (the navigation study's Gazebo "house" world is a furnished
multi-room floor; its plan is not published, so this one is ours): a living room and a kitchen
along the bottom, a 1.2 m hallway across the middle, two bedrooms and a bathroom along the top —
five rooms and the hallway. Every doorway is `DOOR_WIDTH` wide, about twice the TurtleBot3
Waffle's 0.306 m width. Every obstacle is an axis-aligned box `(cx, cy, hx, hy)` (centre and
half sizes [m]); walkers are circles. The MJCF (`build_xml`), the analytic lidar and
collision test (`geometry`) and the ground-truth map all read these tables.
"""

from __future__ import annotations

import numpy as np

WIDTH, HEIGHT = 10.0, 8.0
"""Outer size of the house [m] (x, y); the outer walls' centre lines lie on its border."""
WALL_HALF = 0.05
"""Half thickness of every wall [m]."""
WALL_HEIGHT = 0.8
"""Wall and door height [m] (above the lidar's 0.2 m plane)."""
DOOR_WIDTH = 0.65
"""Clear width of every doorway [m]: ≈ 2 × the Waffle's 0.306 m width."""

# Doorways: (axis of the wall, wall coordinate, gap centre along the wall).
DOORS: tuple[tuple[str, float, float], ...] = (
    ("y", 3.5, 2.4),    # living room ↔ hallway
    ("y", 3.5, 7.4),    # kitchen ↔ hallway
    ("x", 5.0, 1.6),    # living room ↔ kitchen
    ("y", 4.7, 1.9),    # hallway ↔ bedroom 1
    ("y", 4.7, 4.75),   # hallway ↔ bathroom
    ("y", 4.7, 8.2),    # hallway ↔ bedroom 2
)
"""Each doorway: `(axis, c, s)`: on the wall `axis = c` (`"y"`: a horizontal wall at
y = c), centred at `s` along it."""

# Wall centre lines: (axis, c, from, to).
_WALL_LINES = (
    ("y", 0.0, 0.0, WIDTH), ("y", HEIGHT, 0.0, WIDTH), ("x", 0.0, 0.0, HEIGHT), ("x", WIDTH, 0.0, HEIGHT),
    ("y", 3.5, 0.0, WIDTH), ("y", 4.7, 0.0, WIDTH),
    ("x", 5.0, 0.0, 3.5), ("x", 3.5, 4.7, HEIGHT), ("x", 6.0, 4.7, HEIGHT),
)

FURNITURE = np.array([
    (1.0, 1.3, 0.40, 0.90),   # living room: sofa
    (3.3, 1.6, 0.50, 0.35),   # living room: table
    (9.55, 1.8, 0.35, 1.10),  # kitchen: counter
    (7.3, 1.6, 0.45, 0.45),   # kitchen: table
    (1.2, 6.9, 0.90, 0.80),   # bedroom 1: bed
    (4.75, 7.55, 0.65, 0.35),  # bathroom: tub
    (8.9, 6.9, 0.90, 0.80),   # bedroom 2: bed
    (6.6, 6.9, 0.35, 0.50),   # bedroom 2: desk
], np.float32)
"""float32 [F, 4] furniture boxes at their mapped (default) places: (cx, cy, hx, hy) [m]."""
FURNITURE_HEIGHT = 0.5
"""Furniture height [m] (the lidar at 0.2 m sees it)."""

WALKER_RADIUS = 0.25
"""Radius of a walking person [m]."""
WALKER_ROUTES = np.array([
    ((0.8, 4.1), (9.2, 4.1)),    # along the hallway
    ((2.0, 2.6), (4.5, 2.6)),    # across the living room
    ((6.0, 0.6), (8.6, 0.6)),    # across the kitchen
], np.float32)
"""float32 [P, 2, 2] each walker's two turning points (x, y) [m]; it walks between them."""
WALKER_SPEED = 0.3
"""Walking speed [m/s] (slow indoor walking; the robot's top speed is 0.26 m/s)."""


def wall_boxes() -> np.ndarray:
    """float32 [K, 4] the walls as boxes (cx, cy, hx, hy) [m], each wall line split at its doorways."""
    boxes = []
    for axis, c, lo, hi in _WALL_LINES:
        gaps = sorted(s for a, cc, s in DOORS if a == axis and cc == c and lo < s < hi)
        edges = [lo - WALL_HALF]
        for s in gaps:
            edges += [s - DOOR_WIDTH / 2, s + DOOR_WIDTH / 2]
        edges.append(hi + WALL_HALF)
        for a, b in zip(edges[::2], edges[1::2]):
            mid, half = (a + b) / 2, (b - a) / 2
            boxes.append((mid, c, half, WALL_HALF) if axis == "y" else (c, mid, WALL_HALF, half))
    return np.array(boxes, np.float32)


def door_boxes() -> np.ndarray:
    """float32 [D, 4] each doorway's door panel when shut (cx, cy, hx, hy) [m]."""
    return np.array([(s, c, DOOR_WIDTH / 2, WALL_HALF) if a == "y" else (c, s, WALL_HALF, DOOR_WIDTH / 2)
                     for a, c, s in DOORS], np.float32)
