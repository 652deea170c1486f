"""Hierarchies: one manager protocol (`.protocol`), one nested-scan rollout (`.rollout`),
HIRO and the dissertation's managers (`.hiro`, `.pheromone`), and selection / rule
switching over frozen workers (`.select`)."""

from hrljax.agents.hrl.hiro import (
    HIROBlendConfig,
    HIROConfig,
    HIRODQNConfig,
    HIROFrozenConfig,
    HIROPheromoneConfig,
    HIRORandomConfig,
    make_train,
)
from hrljax.agents.hrl.protocol import Manager, Segment, WorkerView
from hrljax.agents.hrl.rollout import HierarchyState, Worker, WorkerStep

__all__ = [
    "HIROBlendConfig", "HIROConfig", "HIRODQNConfig", "HIROFrozenConfig", "HIROPheromoneConfig",
    "HIRORandomConfig", "HierarchyState", "Manager", "Segment", "Worker", "WorkerStep", "WorkerView",
    "make_train",
]
