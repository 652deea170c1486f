"""Env tests. :data:`FULL` and :data:`SIBLINGS` split the registered envs by MJCF model for the
registry contract (``test_registry_loop.py``, ``test_registry_siblings.py``)."""

from __future__ import annotations

import hrljax


def model_of(name: str) -> str:
    """The MJCF file a registered env steps (its own name for an env without one)."""
    return str(getattr(hrljax.make(name).unwrapped, "xml_path", name))


def _split_by_model() -> tuple[list[str], list[str]]:
    """(FULL, SIBLINGS): the first registered task of each MJCF model (and every env without
    one), and the other tasks on an already covered model."""
    full, siblings, seen = [], [], set()
    for name in hrljax.registered():
        model = model_of(name)
        (siblings if model in seen else full).append(name)
        seen.add(model)
    return full, siblings


FULL, SIBLINGS = _split_by_model()
