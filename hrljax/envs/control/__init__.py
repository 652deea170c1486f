"""The control study's plants and environments ("Application of deep reinforcement learning for
control problems", NTNU 2019; docs/studies/control.md).

Registers (all `mjx=False`): `first_order` and `second_order` (constant setpoint 5 from
x₀ = 0), `setpoint_change`, `input_disturbance`, `output_disturbance` (second-order plant),
`pid_tuning`, `online_tuning`, `output_adjustment` (PID inside, setpoint-change scenario).
"""

from hrljax.envs.control import plants
from hrljax.envs.control.envs import ControlConfig, ControlData, ControlEnv, ControlParams
from hrljax.envs.control.pid import PIDConfig, PIDState, pid_init, pid_step
from hrljax.envs.control.tuning import (
    HAND_GAINS,
    OnlineTuning,
    OutputAdjustment,
    PidTuning,
    TuningConfig,
    TuningData,
    pid_config,
    pid_rollout,
)
from hrljax.envs.registry import register

_DDPG = {"ddpg": {"actor_hidden": (400, 300), "critic_hidden": (400, 300)}}
"""Spinning Up's DDPG network (the study's Table 3.2); the rest of DDPGConfig's defaults match it."""

register("first_order", ControlEnv, ControlConfig(order="first", scenario="constant"), mjx=False,
         train_defaults=_DDPG)
register("second_order", ControlEnv, ControlConfig(order="second", scenario="constant"), mjx=False,
         train_defaults=_DDPG)
for _scenario in ("setpoint_change", "input_disturbance", "output_disturbance"):
    register(_scenario, ControlEnv, ControlConfig(scenario=_scenario), mjx=False, train_defaults=_DDPG)
register("pid_tuning", PidTuning, TuningConfig(), mjx=False, train_defaults=_DDPG)
register("online_tuning", OnlineTuning, TuningConfig(), mjx=False, train_defaults=_DDPG)
register("output_adjustment", OutputAdjustment, TuningConfig(), mjx=False, train_defaults=_DDPG)

__all__ = [
    "HAND_GAINS", "ControlConfig", "ControlData", "ControlEnv", "ControlParams", "OnlineTuning",
    "OutputAdjustment", "PIDConfig", "PIDState", "PidTuning", "TuningConfig", "TuningData",
    "pid_config", "pid_init", "pid_rollout", "pid_step", "plants",
]
