"""DQN (Mnih et al. 2015) with van Hasselt et al.'s (2016) double-Q target, trained under jit;
see `.train`."""

from hrljax.agents.common.acting import epsilon_greedy, linear_epsilon
from hrljax.agents.dqn.train import DQNConfig, DQNState, make_train

__all__ = ["DQNConfig", "DQNState", "epsilon_greedy", "linear_epsilon", "make_train"]
