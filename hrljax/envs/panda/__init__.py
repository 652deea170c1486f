"""The Panda of the Panda study: `panda_reach_avoid` (monolithic), `panda_avoid` and `panda_reach`
(the hybrid controller's two sub-controllers)."""

from hrljax.envs.panda.panda import (
    SCENARIOS,
    TASKS,
    PandaConfig,
    PandaEnv,
    PandaParams,
    evaluation_env,
    scenario_params,
)
from hrljax.envs.registry import register

_PENALTIES = {"reach_avoid": (4.0, 4.0), "avoid": (10.0, 10.0), "reach": (0.0, 4.0)}
DDPG_DEFAULTS = dict(num_envs=16, total_steps=400_000, chunk_steps=4_000, learning_starts=4_000, batch_size=128,
                     actor_hidden=(128, 128), critic_hidden=(128, 128), buffer_size=200_000, updates_per_step=8,
                     gamma=0.95)
"""DDPG settings shared by every Panda controller: 16 envs, 8 updates per vectorised step,
128×128 networks, 4k warm-up steps, γ = 0.95, 400k steps, critic Adam 1e-3 (the actor's rate is
per task, `ACTOR_LR`). Measured on `panda_reach_avoid` (2 seeds, 300k steps): with
γ = 0.99 and 4 updates the critic's Q drifted up to +19 while the arm never reached (0 % success
at 150k); γ = 0.95 with 8 updates reached 81–87 % greedy success."""

ACTOR_LR = {"reach_avoid": 1e-4, "avoid": 1e-3, "reach": 1e-3}
"""The actor's Adam rate per task. Measured (5 seeds × 400k steps, 1000 random episodes per
seed): the monolithic controller at 1e-4 (DDPG's own, Lillicrap et al. 2016)
collides in 4.0 ± 1.3 % of episodes against 6.6 ± 3.1 % at 1e-3; but the reaching and avoiding
sub-controllers at 1e-4 fall to 81 % and 31 % success within their budgets
(docs/studies/panda.md), so they keep 1e-3."""


def ddpg_defaults(task: str) -> dict:
    """The registered DDPG settings of `panda_<task>`: `DDPG_DEFAULTS` plus the task's
    `ACTOR_LR`."""
    return dict(DDPG_DEFAULTS, actor_lr=ACTOR_LR[task])


for _task in TASKS:
    _p_o, _p_s = _PENALTIES[_task]
    register(f"panda_{_task}", lambda config, _task=_task: PandaEnv(_task, config),
             PandaConfig(p_o=_p_o, p_s=_p_s), mjx=True, train_defaults={"ddpg": ddpg_defaults(_task)})

__all__ = ["ACTOR_LR", "DDPG_DEFAULTS", "SCENARIOS", "TASKS", "PandaConfig", "PandaEnv", "PandaParams", "evaluation_env",
           "scenario_params"]
