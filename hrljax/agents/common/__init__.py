"""Plumbing shared by every agent: transitions and replay, GAE, observation normalisation,
target updates and exploration noise. All pure JAX, safe under `jit`, `vmap` and `scan`."""

from hrljax.agents.common.gae import gae
from hrljax.agents.common.noise import OUState, gaussian_noise, ou_init, ou_reset, ou_step
from hrljax.agents.common.normalise import RunningStats, normalise, stats_init, stats_update
from hrljax.agents.common.replay import (
    ReplayBuffer,
    Transition,
    replay_add,
    replay_init,
    replay_sample,
    transition,
)
from hrljax.agents.common.targets import polyak

__all__ = [
    "OUState",
    "ReplayBuffer",
    "RunningStats",
    "Transition",
    "gae",
    "gaussian_noise",
    "normalise",
    "ou_init",
    "ou_reset",
    "ou_step",
    "polyak",
    "replay_add",
    "replay_init",
    "replay_sample",
    "stats_init",
    "stats_update",
    "transition",
]
