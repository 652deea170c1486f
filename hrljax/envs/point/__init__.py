"""The Point environments of seed 001: ``point_maze``, ``point_push``, ``point_fall``."""

from hrljax.envs.point.layouts import LAYOUTS, Layout
from hrljax.envs.point.point import PointConfig, PointEnv, PointParams
from hrljax.envs.registry import register

for _name, _layout in LAYOUTS.items():
    register(_name, lambda config, _layout=_layout: PointEnv(_layout, config), PointConfig(), mjx=True)

__all__ = ["LAYOUTS", "Layout", "PointConfig", "PointEnv", "PointParams"]
