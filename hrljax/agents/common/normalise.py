"""Running observation normalisation: exact streaming mean/variance (Chan et al. 1979).

`stats_init` → `stats_update` on every batch of observations → `normalise` before the
networks. The stats are a small pytree, so they live in the training state and vmap over seeds.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

_PRIOR_COUNT = 1e-4
"""Pseudo-count of the initial (mean 0, var 1) prior; keeps the first update well defined."""

_VAR_EPS = 1e-8
"""Added to the variance before the square root in `normalise`."""


@struct.dataclass
class RunningStats:
    """Streaming per-dimension moments.

    Attributes:
      mean: float32 [d] — running mean.
      var: float32 [d] — running (population) variance.
      count: float32 [] — number of samples seen, plus the prior pseudo-count 1e-4.
    """

    mean: jax.Array
    var: jax.Array
    count: jax.Array


def stats_init(dim: int) -> RunningStats:
    """Stats for `dim`-dimensional data: mean 0, var 1, count 1e-4 (a negligible prior)."""
    return RunningStats(
        mean=jnp.zeros((int(dim),), jnp.float32),
        var=jnp.ones((int(dim),), jnp.float32),
        count=jnp.asarray(_PRIOR_COUNT, jnp.float32),
    )


def stats_update(stats: RunningStats, batch: jax.Array) -> RunningStats:
    """Merges a batch into the stats with the parallel (Chan) combination of moments.

    Args:
      stats: current stats, mean/var [d].
      batch: float32 [N, d] samples (any leading axes [..., d] are flattened into N).

    Returns:
      Stats equal to the mean and population variance of all samples seen so far (up to the
      1e-4 prior pseudo-count).
    """
    batch = jnp.reshape(jnp.asarray(batch, jnp.float32), (-1, stats.mean.shape[-1]))
    n = jnp.asarray(batch.shape[0], jnp.float32)
    batch_mean = jnp.mean(batch, axis=0)
    batch_var = jnp.var(batch, axis=0)
    total = stats.count + n
    delta = batch_mean - stats.mean
    mean = stats.mean + delta * (n / total)
    m2 = stats.var * stats.count + batch_var * n + jnp.square(delta) * (stats.count * n / total)
    return RunningStats(mean=mean, var=m2 / total, count=total)


def normalise(stats: RunningStats, x: jax.Array, clip: float = 10.0) -> jax.Array:
    """`(x - mean) / sqrt(var + 1e-8)` clipped to `[-clip, clip]`; x float32 [..., d] -> [..., d]."""
    z = (x - stats.mean) / jnp.sqrt(stats.var + _VAR_EPS)
    return jnp.clip(z, -clip, clip)
