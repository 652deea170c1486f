"""Config validation shared by every agent's `__post_init__`: one wording for each kind of
error, always naming the field, the value and what was expected."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any


def check_fields(config: Any, positive: Iterable[str] = (), unit: Iterable[str] = (),
                 nonnegative: Iterable[str] = (), choices: dict[str, tuple] | None = None) -> None:
    """Raises `ValueError` for the first field of `config` outside its range.

    Args:
      positive: fields that must be > 0.
      unit: fields that must lie in [0, 1].
      nonnegative: fields that must be >= 0.
      choices: field -> the allowed values.
    """
    for name in positive:
        if not getattr(config, name) > 0:
            raise ValueError(f"{name} must be > 0, got {getattr(config, name)!r}")
    for name in unit:
        if not 0.0 <= getattr(config, name) <= 1.0:
            raise ValueError(f"{name} must be in [0, 1], got {getattr(config, name)!r}")
    for name in nonnegative:
        if not getattr(config, name) >= 0:
            raise ValueError(f"{name} must be >= 0, got {getattr(config, name)!r}")
    for name, allowed in (choices or {}).items():
        if getattr(config, name) not in allowed:
            options = " or ".join(repr(a) for a in allowed)
            raise ValueError(f"{name} must be {options}, got {getattr(config, name)!r}")


def check_chunk_multiple(config: Any) -> None:
    """`chunk_steps` must be a whole number of vectorised steps."""
    if config.chunk_steps % config.num_envs:
        raise ValueError(f"chunk_steps ({config.chunk_steps}) must be a multiple of num_envs ({config.num_envs})")
