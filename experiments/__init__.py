"""Benchmarks and studies (``python -m experiments.<name>``); each writes under ``benchmarks/``."""


def batch_shardings():
    """``(split, whole)``: ``NamedSharding``s over every local device that split an array's
    leading (batch) axis, and that replicate it. Call after :func:`hrljax.runtime.use_host_devices`."""
    import jax
    import numpy as np
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    mesh = Mesh(np.array(jax.local_devices()), ("batch",))
    return NamedSharding(mesh, PartitionSpec("batch")), NamedSharding(mesh, PartitionSpec())
