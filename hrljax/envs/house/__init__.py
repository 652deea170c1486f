"""The house of the navigation study: `house_nav` (a Waffle-class robot, lidar, point goals)."""

from hrljax.envs.house.house import HouseConfig, HouseNavEnv, HouseParams
from hrljax.envs.registry import register

register("house_nav", lambda config: HouseNavEnv(config), HouseConfig(), mjx=True, bench=False)

__all__ = ["HouseConfig", "HouseNavEnv", "HouseParams"]
