"""Which agents exist: algorithm name → (config class, `make_train`), imported on demand."""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable, Iterable
from typing import Any

from hrljax.envs.overrides import parse_overrides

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


def config_overrides(name: str, items: Iterable[str]) -> dict[str, Any]:
    """`("critic_lr=1e-3", "actor_hidden=[64,64]")` → typed field values of algorithm `name`'s
    config, for `dataclasses.replace`: values are read as JSON (`hrljax.envs.overrides.parse_overrides`),
    JSON lists become the tuples the fields hold, and a field whose default is a string keeps
    the text as given. ValueError names an item without `=` or a field the config lacks (and
    lists the valid ones)."""
    items = tuple(str(i) for i in items)
    fields = {f.name: f for f in dataclasses.fields(agent(name)[0])}
    text = {key: value for key, _, value in (i.partition("=") for i in items)}
    out = {}
    for key, value in parse_overrides(items).items():
        if key not in fields:
            raise ValueError(f"{key}: not a field of {name}'s config; expected one of {', '.join(sorted(fields))}")
        default = fields[key].default
        if isinstance(default, str):
            value = text[key]
        elif isinstance(value, list):
            value = tuple(value)
        out[key] = value
    return out
