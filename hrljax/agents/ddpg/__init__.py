"""DDPG (Lillicrap et al. 2016) trained under jit; see `.train`."""

from hrljax.agents.ddpg.train import DDPGConfig, OffPolicyState, make_train

__all__ = ["DDPGConfig", "OffPolicyState", "make_train"]
