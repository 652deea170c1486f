"""PPO (Schulman et al. 2017) for continuous and discrete actions, trained under jit; see `.train`."""

from hrljax.agents.ppo.train import PPOConfig, PPOLearnerConfig, PPOState, make_train, value

__all__ = ["PPOConfig", "PPOLearnerConfig", "PPOState", "make_train", "value"]
