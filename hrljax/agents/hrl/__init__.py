"""Hierarchies: one manager protocol (`.protocol`), one nested-scan rollout (`.rollout`),
HIRO and the dissertation's managers (`.hiro`, `.hiro_managers`, `.pheromone`), and selection /
rule switching over frozen workers (`.select`, `.selectors`)."""

from hrljax.agents.hrl.hiro import (
    DQNManagerConfig,
    HIROBlendConfig,
    HIROConfig,
    HIRODQNConfig,
    HIROFrozenConfig,
    HIROPheromoneConfig,
    HIRORandomConfig,
    PheromoneManagerConfig,
    RandomManagerConfig,
    TD3ManagerConfig,
    make_train,
)
from hrljax.agents.hrl.protocol import Manager, Segment, WorkerView
from hrljax.agents.hrl.rollout import HierarchyState, Worker, WorkerStep

__all__ = [
    "DQNManagerConfig", "HIROBlendConfig", "HIROConfig", "HIRODQNConfig", "HIROFrozenConfig", "HIROPheromoneConfig",
    "HIRORandomConfig", "HierarchyState", "Manager", "Segment", "Worker", "WorkerStep", "WorkerView",
    "PheromoneManagerConfig", "RandomManagerConfig", "TD3ManagerConfig", "make_train",
]
