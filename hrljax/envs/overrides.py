"""Env config overrides given as text: `KEY=VALUE` strings, as `--env-overrides` and a run's
`config.json` hold them.

The lowest layer that reads them: the runner (`hrljax.runner.RunConfig`), a loaded run
(`hrljax.agents.runs.load_run`) and the pipelines' stage records all parse them here, so a
value means the same thing everywhere.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from typing import Any

from hrljax.envs.registry import make_config


def parse_overrides(items: Iterable[str]) -> dict[str, Any]:
    """`("p_o=1", "tau_o=0.05")` → `{"p_o": 1, "tau_o": 0.05}`: each value is read as JSON
    (numbers, booleans, null), else kept as the string; ValueError names an item without `=`
    or without a key."""
    out = {}
    for item in items:
        key, sep, value = str(item).partition("=")
        if not sep or not key:
            raise ValueError(f"env override {item!r}: expected KEY=VALUE")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def resolved_env_config(env: str, env_overrides: Iterable[str]) -> Any:
    """The config `env` trains on: its registered defaults with `env_overrides`
    (`KEY=VALUE` strings, `parse_overrides`) applied; ValueError naming a bad one."""
    return make_config(env, **parse_overrides(env_overrides))
