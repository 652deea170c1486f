"""Benchmarks and studies (`python -m experiments.<name>`); each writes under `benchmarks/`."""


def batch_shardings():
    """`(split, whole)`: `NamedSharding`s over every local device that split an array's
    leading (batch) axis, and that replicate it. Call after `hrljax.runtime.use_host_devices`."""
    import jax
    import numpy as np
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    mesh = Mesh(np.array(jax.local_devices()), ("batch",))
    return NamedSharding(mesh, PartitionSpec("batch")), NamedSharding(mesh, PartitionSpec())


def paired_rounds(mjx_round, c_round, n: int) -> list[tuple[float, float]]:
    """`n` paired rounds of MJX against the C library: `[(mjx_rate, c_rate), ...]`.

    Each round runs `mjx_round()` and then `c_round()` back to back, so that this machine's
    drift (its throughput moves by ±20 % over minutes) hits both alike; the ratio to report is the
    median of the rounds' quotients. C's figure is the better of two rollouts: with a large replay
    (the orchard's 233 MB scene) the first C rollout right after an MJX round ran up to 25 % slower,
    the second never.
    """
    return [(mjx_round(), max(c_round(), c_round())) for _ in range(n)]
