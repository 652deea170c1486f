"""Shared test set-up: the persistent compilation cache and cached env instances."""

from __future__ import annotations

import functools

import pytest

from hrljax.io.cache import enable_compilation_cache

enable_compilation_cache()


@functools.cache
def cached_env(name: str, **overrides):
    """One env instance per (name, overrides) for the whole session; envs are immutable."""
    import hrljax

    return hrljax.make(name, **overrides)


@pytest.fixture
def make_env():
    """``make_env(name, **overrides)`` returning a shared bare env."""
    return cached_env
