"""hrljax: hierarchical reinforcement learning on MuJoCo/MJX physics, end to end under ``jax.jit``.

Entry points: :func:`make` and :func:`registered` for environments (:mod:`hrljax.envs`), and
:func:`hrljax.io.cache.enable_compilation_cache` for the persistent XLA cache.
"""

from hrljax.envs import make, registered, wrap

__all__ = ["make", "registered", "wrap"]
__version__ = "0.1.0"
