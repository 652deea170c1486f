"""hrljax: hierarchical reinforcement learning on MuJoCo/MJX physics, end to end under `jax.jit`.

Entry points: `make` and `registered` for environments (`hrljax.envs`), and
`hrljax.io.cache.enable_compilation_cache` for the persistent XLA cache. Importing
`hrljax` sets the XLA flags of `hrljax.runtime` (faster MJX compilation).
"""

from hrljax import runtime

runtime.configure()  # XLA flags must be set before JAX starts its backend; see hrljax/runtime.py

from hrljax.envs import make, registered, wrap  # noqa: E402

__all__ = ["make", "registered", "wrap"]
__version__ = "0.3.0"
