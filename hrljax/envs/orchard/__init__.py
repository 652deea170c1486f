"""The orchard of the orchard study: `orchard` and the four workers' training envs `orchard_<task>`."""

from hrljax.envs.orchard.orchard import (
    ARM_ACTIONS,
    BASE_ACTIONS,
    OBS_BLOCKS,
    TASK_ACTIONS,
    TASKS,
    WORKER_ORDER,
    OrchardConfig,
    OrchardEnv,
    OrchardParams,
    harvest_rule,
)
from hrljax.envs.registry import register
from hrljax.envs.wrappers import ObservationHistory


def make_orchard(task: str, config: OrchardConfig):
    """The orchard task `task`; inside `ObservationHistory` when `config.obs_lags`
    asks for past observations."""
    env = OrchardEnv(task, config)
    return ObservationHistory(env, config.obs_lags) if config.obs_lags else env


_LENGTHS = {"orchard": 600, "arm_reach": 100, "arm_avoid": 100, "base_reach": 200, "base_avoid": 200}
for _task in TASKS:
    register("orchard" if _task == "orchard" else f"orchard_{_task}",
             lambda config, _task=_task: make_orchard(_task, config),
             OrchardConfig(episode_length=_LENGTHS[_task]), mjx=True, bench=_task == "orchard")

__all__ = ["ARM_ACTIONS", "BASE_ACTIONS", "OBS_BLOCKS", "TASK_ACTIONS", "TASKS", "OrchardConfig", "OrchardEnv",
           "OrchardParams", "WORKER_ORDER", "harvest_rule", "make_orchard"]
