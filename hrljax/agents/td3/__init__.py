"""TD3 (Fujimoto et al. 2018): DDPG's pieces with twin critics, a policy delay of 2 and target
policy smoothing. No code of its own beyond these defaults — `make_train` is DDPG's."""

from __future__ import annotations

import dataclasses

from hrljax.agents.ddpg.train import DDPGConfig, DDPGLearnerConfig, make_train


@dataclasses.dataclass(frozen=True)
class TD3LearnerConfig(DDPGLearnerConfig):
    """One TD3 learner (a level of a hierarchy holds one); defaults from the TD3 settings of HIRO's
    original code (docs/studies/hrl.md): actor lr 1e-4, critic lr 1e-3, τ 0.005, delay 2, batch
    100, target noise 0.2 clipped ±0.5."""

    actor_lr: float = 1e-4
    """Adam learning rate of the actor (HIRO code)."""
    twin_critics: bool = True
    """Clipped double Q."""
    policy_delay: int = 2
    """Critic updates per actor and target update."""
    target_noise: float = 0.2
    """Std of the target policy smoothing noise."""
    target_noise_clip: float = 0.5
    """Clip of the target policy smoothing noise."""


@dataclasses.dataclass(frozen=True)
class TD3Config(TD3LearnerConfig, DDPGConfig):
    """TD3 hyperparameters: `TD3LearnerConfig`'s defaults and `DDPGConfig`'s run fields."""


__all__ = ["TD3Config", "TD3LearnerConfig", "make_train"]
