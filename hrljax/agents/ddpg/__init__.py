"""DDPG (Lillicrap et al. 2016) trained under jit; see `.train`."""

from hrljax.agents.ddpg.train import DDPGConfig, DDPGLearnerConfig, OffPolicyState, make_train

__all__ = ["DDPGConfig", "DDPGLearnerConfig", "OffPolicyState", "make_train"]
