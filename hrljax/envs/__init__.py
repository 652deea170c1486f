"""Environments: the contract (`.base`), MJX base (`.mjx_env`), wrappers, registry.

Importing this package registers every built-in env.
"""

from hrljax.envs import classic as _classic  # noqa: F401  (registers mountain_car*, probe_*)
from hrljax.envs import control as _control  # noqa: F401  (registers first_order, setpoint_change, pid_tuning, ...)
from hrljax.envs import house as _house  # noqa: F401  (registers house_nav)
from hrljax.envs import orchard as _orchard  # noqa: F401  (registers orchard, orchard_<worker task>)
from hrljax.envs import panda as _panda  # noqa: F401  (registers panda_reach_avoid, panda_avoid, panda_reach)
from hrljax.envs import point as _point  # noqa: F401  (registers point_maze, point_push, point_fall)
from hrljax.envs.base import Bounds, Env, State
from hrljax.envs.registry import make, make_config, register, registered, train_defaults
from hrljax.envs.wrappers import AutoReset, TimeLimit, VmapWrapper, wrap

__all__ = [
    "AutoReset", "Bounds", "Env", "State", "TimeLimit", "VmapWrapper",
    "make", "make_config", "register", "registered", "train_defaults", "wrap",
]
