"""Networks shared by every agent: MLP torsos, deterministic actors, (twin) Q critics, value and
categorical heads. Flax linen modules: parameters are plain pytrees, so they jit, vmap over
seeds and checkpoint like any other state."""

from hrljax.networks.mlp import MLP, Actor, Critic, DiscreteQ, TwinCritic

__all__ = ["MLP", "Actor", "Critic", "DiscreteQ", "TwinCritic"]
