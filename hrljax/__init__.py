"""hrljax: hierarchical reinforcement learning on MuJoCo/MJX physics, end to end under ``jax.jit``.

Entry points: :func:`make` and :func:`registered` for environments (:mod:`hrljax.envs`), and
:func:`hrljax.io.cache.enable_compilation_cache` for the persistent XLA cache. Importing
``hrljax`` sets the XLA flags of :mod:`hrljax.runtime` (faster MJX compilation).
"""

from hrljax import runtime

runtime.configure()  # XLA flags must be set before JAX starts its backend; see hrljax/runtime.py

from hrljax.envs import make, registered, wrap  # noqa: E402

__all__ = ["make", "registered", "wrap"]
__version__ = "0.1.0"
