"""The persistent XLA compilation cache shared by tests, benchmarks and training runs.

MJX programs take seconds to compile on CPU; caching the compiled executables on disk makes a
second run (or a second test process) skip that. The folder is `$HRLJAX_CACHE_DIR` if set,
else `~/.cache/hrljax/xla`.
"""

from __future__ import annotations

import os
import pathlib

import jax


def cache_dir() -> pathlib.Path:
    """The cache folder (not created)."""
    default = pathlib.Path.home() / ".cache" / "hrljax" / "xla"
    return pathlib.Path(os.environ.get("HRLJAX_CACHE_DIR", default))


def enable_compilation_cache(path: str | os.PathLike | None = None) -> pathlib.Path:
    """Turns the persistent cache on for this process, caching every compile; returns the folder."""
    folder = pathlib.Path(path) if path is not None else cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
    return folder
