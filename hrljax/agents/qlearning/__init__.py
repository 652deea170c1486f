"""Tabular Q-learning (Watkins 1989) over a uniform grid of observation buckets, trained under
jit; the navigation study's MountainCar baseline (12×12 buckets). See `.train`."""

from hrljax.agents.qlearning.train import (
    Discretiser,
    QLearningConfig,
    QLearningState,
    make_train,
    q_update,
)

__all__ = ["Discretiser", "QLearningConfig", "QLearningState", "make_train", "q_update"]
