"""The Panda of seed 002: ``panda_reach_avoid`` (monolithic), ``panda_avoid`` and ``panda_reach``
(the hybrid controller's two sub-controllers)."""

from hrljax.envs.panda.panda import SCENARIOS, TASKS, PandaConfig, PandaEnv, PandaParams, scenario_params
from hrljax.envs.registry import register

_PENALTIES = {"reach_avoid": (4.0, 4.0), "avoid": (10.0, 10.0), "reach": (0.0, 4.0)}
for _task in TASKS:
    _p_o, _p_s = _PENALTIES[_task]
    register(f"panda_{_task}", lambda config, _task=_task: PandaEnv(_task, config),
             PandaConfig(p_o=_p_o, p_s=_p_s), mjx=True)

__all__ = ["SCENARIOS", "TASKS", "PandaConfig", "PandaEnv", "PandaParams", "scenario_params"]
