"""Which agents exist: algorithm name → (config class, `make_train`), imported on demand."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

_ALGOS: dict[str, tuple[str, str]] = {
    # name: (module, config class); each module defines make_train(config, env) -> Trainer.
    "ddpg": ("hrljax.agents.ddpg", "DDPGConfig"),
    "td3": ("hrljax.agents.td3", "TD3Config"),
    "ppo": ("hrljax.agents.ppo", "PPOConfig"),
    "dqn": ("hrljax.agents.dqn", "DQNConfig"),
    "qlearning": ("hrljax.agents.qlearning", "QLearningConfig"),
    "hddpg": ("hrljax.agents.hrl.pretrained", "HDDPGConfig"),
    "hppo": ("hrljax.agents.hrl.pretrained", "HPPOConfig"),
    "hiro": ("hrljax.agents.hrl", "HIROConfig"),
    "hiro_dqn": ("hrljax.agents.hrl", "HIRODQNConfig"),
    "hiro_frozen": ("hrljax.agents.hrl", "HIROFrozenConfig"),
    "hiro_random": ("hrljax.agents.hrl", "HIRORandomConfig"),
    "hiro_pheromone": ("hrljax.agents.hrl", "HIROPheromoneConfig"),
    "hiro_blend": ("hrljax.agents.hrl", "HIROBlendConfig"),
}


def algorithms() -> list[str]:
    """Sorted algorithm names."""
    return sorted(_ALGOS)


def agent(name: str) -> tuple[type, Callable[[Any, Any], Any]]:
    """`(config_class, make_train)` of algorithm `name`; ValueError lists the valid ones."""
    if name not in _ALGOS:
        raise ValueError(f"unknown algo {name!r}; expected one of: {', '.join(algorithms())}")
    module, config = _ALGOS[name]
    mod = importlib.import_module(module)
    return getattr(mod, config), mod.make_train
