"""Target-network updates."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp


def polyak(target: Any, online: Any, tau: float | jax.Array) -> Any:
    """Polyak (soft) update `(1 - tau) * target + tau * online`, leaf by leaf.

    Args:
      target: pytree of float arrays (the target network's parameters).
      online: pytree with the same structure and shapes (the online parameters).
      tau: fraction of the online parameters taken per update, in [0, 1]; 0 keeps the target,
        1 copies the online parameters exactly (may be traced).

    Returns:
      The new target pytree, same structure and dtypes as `target`.
    """
    return jax.tree.map(lambda t, o: ((1.0 - tau) * t + tau * o).astype(jnp.asarray(t).dtype), target, online)
