"""The environment registry: `hrljax.make(name, **overrides)` and `hrljax.registered()`.

Each entry pairs a frozen config dataclass (its fields are the valid overrides, each with a
docstring) with a factory `config -> Env`. One dict holds everything about an entry.
"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Callable
from typing import Any

from hrljax.envs.base import Env


@dataclasses.dataclass(frozen=True)
class Entry:
    """One registered environment."""

    factory: Callable[[Any], Env]
    """Builds the env from a config instance."""
    config: Any
    """The default config (a frozen dataclass instance); overrides replace its fields."""
    mjx: bool
    """Whether the env's physics is MJX (`make bench` measures those against the C library)."""
    bench: bool = True
    """Whether `make bench` measures it by default (False for variants that share another
    entry's model and physics, e.g. the orchard's worker envs)."""
    train_defaults: Any = dataclasses.field(default_factory=dict)
    """`{algo: {agent config field: value}}`: what `make train ENV=<name> ALGO=<algo>` uses
    instead of the agent config's generic defaults (flags given on the command line still win)."""


_REGISTRY: dict[str, Entry] = {}


def register(name: str, factory: Callable[[Any], Env], config: Any, mjx: bool, bench: bool = True,
             train_defaults: dict[str, dict[str, Any]] | None = None) -> None:
    """Adds an env under `name` (fields: `Entry`); re-registering a name is an error."""
    if name in _REGISTRY:
        raise ValueError(f"env {name!r} is already registered")
    if not dataclasses.is_dataclass(config):
        raise TypeError(f"config for {name!r} must be a dataclass instance, got {type(config).__name__}")
    _REGISTRY[name] = Entry(factory=factory, config=config, mjx=mjx, bench=bench,
                            train_defaults={k: dict(v) for k, v in (train_defaults or {}).items()})


def train_defaults(name: str, algo: str) -> dict[str, Any]:
    """The agent config fields registered for training `algo` on env `name` (`{}`: none)."""
    if name not in _REGISTRY:
        raise ValueError(f"unknown env {name!r}; registered envs: {', '.join(registered())}")
    return dict(_REGISTRY[name].train_defaults.get(algo, {}))


def registered(mjx_only: bool = False, bench_only: bool = False) -> list[str]:
    """Sorted names of every registered env (only MJX ones with `mjx_only`; only those
    `make bench` measures by default with `bench_only`)."""
    return sorted(n for n, e in _REGISTRY.items() if (e.mjx or not mjx_only) and (e.bench or not bench_only))


def _check_type(env: str, field: dataclasses.Field, value: Any, hints: dict[str, Any]) -> Any:
    """Returns `value` converted to the field's type, or raises `ValueError` naming it."""
    kind = hints[field.name]
    if typing.get_origin(kind) is tuple:  # tuple[int, ...] (a JSON list from the command line)
        item = typing.get_args(kind)[0]
        accepted = (int, float) if item is float else item  # an int is a float, as for scalars
        if not isinstance(value, (list, tuple)) or not all(
                isinstance(v, accepted) and not isinstance(v, bool) for v in value):
            raise ValueError(f"override {field.name}={value!r} for env {env!r}: expected a list of "
                             f"{item.__name__}")
        return tuple(float(v) for v in value) if item is float else tuple(value)
    ok = {
        bool: lambda v: isinstance(v, bool),
        int: lambda v: isinstance(v, int) and not isinstance(v, bool),
        float: lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
        str: lambda v: isinstance(v, str),
    }.get(kind)
    if ok is not None and not ok(value):
        raise ValueError(
            f"override {field.name}={value!r} for env {env!r} has type {type(value).__name__}; "
            f"expected {kind.__name__}"
        )
    return float(value) if kind is float else value


def make_config(name: str, **overrides: Any) -> Any:
    """The config `hrljax.make(name, **overrides)` would build, validated."""
    if name not in _REGISTRY:
        raise ValueError(f"unknown env {name!r}; registered envs: {', '.join(registered())}")
    default = _REGISTRY[name].config
    fields = {f.name: f for f in dataclasses.fields(default)}
    unknown = sorted(set(overrides) - set(fields))
    if unknown:
        raise ValueError(
            f"unknown override(s) {', '.join(unknown)} for env {name!r}; valid: {', '.join(fields)}"
        )
    hints = typing.get_type_hints(type(default))
    checked = {k: _check_type(name, fields[k], v, hints) for k, v in overrides.items()}
    return dataclasses.replace(default, **checked)


def make(name: str, **overrides: Any) -> Env:
    """Builds the bare registered env `name` (wrap it with `hrljax.envs.wrappers.wrap`).

    Raises:
      ValueError: unknown `name` (lists the registered ones), unknown override (lists the
        valid ones) or an override of the wrong type or range (names field and expectation).
    """
    config = make_config(name, **overrides)
    env = _REGISTRY[name].factory(config)
    env.unwrapped.name = name  # a factory may return a wrapper (e.g. ObservationHistory)
    return env
