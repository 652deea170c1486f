"""The Point environments of the HRL adversarial study: `point_maze`, `point_push`, `point_fall`."""

from hrljax.envs.base import Env
from hrljax.envs.point.layouts import LAYOUTS, Layout
from hrljax.envs.point.point import PointConfig, PointEnv, PointParams
from hrljax.envs.registry import register
from hrljax.envs.wrappers import ObservationHistory


def make_point(layout: Layout, config: PointConfig) -> Env:
    """The Point env of `layout`; inside `ObservationHistory` when `config.obs_lags`
    asks for past observations."""
    env = PointEnv(layout, config)
    return ObservationHistory(env, config.obs_lags) if config.obs_lags else env


for _name, _layout in LAYOUTS.items():
    register(_name, lambda config, _layout=_layout: make_point(_layout, config), PointConfig(), mjx=True)

__all__ = ["LAYOUTS", "Layout", "PointConfig", "PointEnv", "PointParams", "make_point"]
