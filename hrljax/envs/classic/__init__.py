"""Pure-JAX classic environments: MountainCar (docs/studies/mountain_car.md) and the RL debugging probes.

Registers `mountain_car`, `mountain_car_continuous`, `probe_constant`,
`probe_obs_reward`, `probe_two_step`, `probe_action_reward` and the hierarchy probe
`probe_goal` (all `mjx=False`).
"""

from hrljax.envs.classic.goal_probe import GoalProbe, GoalProbeConfig, GoalProbeParams
from hrljax.envs.classic.mountain_car import (
    CONTINUOUS_CONFIG,
    MountainCarConfig,
    MountainCarContinuousEnv,
    MountainCarData,
    MountainCarEnv,
    MountainCarParams,
    discrete_index,
)
from hrljax.envs.classic.probes import (
    PROBES,
    ActionRewardProbe,
    ConstantProbe,
    ObsRewardProbe,
    ProbeConfig,
    ProbeData,
    ProbeEnv,
    ProbeParams,
    TwoStepProbe,
)
from hrljax.envs.registry import register

register("mountain_car", MountainCarEnv, MountainCarConfig(), mjx=False)
register("mountain_car_continuous", MountainCarContinuousEnv, CONTINUOUS_CONFIG, mjx=False)
for _name, _cls in PROBES.items():
    register(_name, _cls, ProbeConfig(), mjx=False)
register("probe_goal", GoalProbe, GoalProbeConfig(), mjx=False)

__all__ = [
    "CONTINUOUS_CONFIG", "PROBES", "ActionRewardProbe", "ConstantProbe", "GoalProbe", "GoalProbeConfig",
    "GoalProbeParams", "MountainCarConfig",
    "MountainCarContinuousEnv", "MountainCarData", "MountainCarEnv", "MountainCarParams",
    "ObsRewardProbe", "ProbeConfig", "ProbeData", "ProbeEnv", "ProbeParams", "TwoStepProbe",
    "discrete_index",
]
