"""Shared test set-up: fast compiles, the persistent compilation cache and cached env instances."""

from __future__ import annotations

import functools
import os

import pytest

# before hrljax is imported: cheaper compiles for the whole suite, child processes included
# (see hrljax/runtime.py; set HRLJAX_FAST_COMPILE=0 to test the default code generation)
os.environ.setdefault("HRLJAX_FAST_COMPILE", "1")

from hrljax.io.cache import enable_compilation_cache  # noqa: E402

enable_compilation_cache()


@functools.cache
def cached_env(name: str, **overrides):
    """One env instance per (name, overrides) for the whole session; envs are immutable."""
    import hrljax

    return hrljax.make(name, **overrides)


@pytest.fixture
def make_env():
    """`make_env(name, **overrides)` returning a shared bare env."""
    return cached_env
