"""Every env config field, agent config field and command-line option either works or raises
a ValueError naming the config, the field and its range (`hrljax.validation`): property tests
over every registered env and algorithm (configs only: nothing is compiled)."""

from __future__ import annotations

import dataclasses
import json
import math
import typing

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import hrljax
from hrljax.agents.registry import agent, algorithms
from hrljax.envs import make_config, train_defaults
from hrljax.runner import RunConfig
from hrljax.train import parse
from hrljax.validation import INT_MAX, range_of

BOUNDED = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])

ENV_CONFIGS = {name: make_config(name) for name in hrljax.registered()}
AGENT_CONFIGS = {name: agent(name)[0]() for name in algorithms()}
LEVEL_CONFIGS = {f"{algo}.{f.name}": getattr(config, f.name) for algo, config in AGENT_CONFIGS.items()
                 for f in dataclasses.fields(config) if dataclasses.is_dataclass(getattr(config, f.name))}
"""A hierarchy's levels' own configs (`hiro.worker`, `hppo.learner`, …), by algo and field."""


def _numeric_fields(config) -> list[tuple[str, type, bool]]:
    """`(field, int or float, whether it is a tuple of them)` for each numeric field."""
    out = []
    for field in dataclasses.fields(config):
        hint = typing.get_type_hints(type(config))[field.name]
        args = [a for a in (typing.get_args(hint) if typing.get_origin(hint) in (typing.Union, type(int | None))
                            else (hint,)) if a is not type(None)]
        for a in args:
            if a in (int, float) and a is not bool:
                out.append((field.name, a, False))
            elif a is tuple or typing.get_origin(a) is tuple:
                item = (typing.get_args(a) or (int,))[0]
                if item in (int, float):
                    out.append((field.name, item, True))
    return out


def _numbers(kind: type):
    ints = st.one_of(st.integers(-3, 3), st.integers(-2**40, 2**40), st.sampled_from([INT_MAX, INT_MAX + 1, 2**63]))
    if kind is int:
        return ints
    return st.one_of(ints, st.floats(allow_nan=True, allow_infinity=True), st.floats(-2.0, 2.0))


def _values(kind: type, is_tuple: bool):
    """A numeric value, a tuple of them, or a value of another type."""
    scalar = _numbers(kind)
    wrong = st.one_of(st.text(max_size=3), st.booleans(), st.none())
    good = st.lists(scalar, max_size=3).map(tuple) if is_tuple else scalar
    return st.one_of(good, good, wrong)


def _in_range(config_cls, name, kind, is_tuple, value) -> bool | None:
    """Whether `value` lies in the field's declared range (None: not a well-typed value)."""
    where = range_of(config_cls, name)
    items = value if is_tuple and isinstance(value, tuple) else (value,)
    for v in items:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or (kind is int and not isinstance(v, int)):
            return None
        if isinstance(v, float) and not math.isfinite(v):
            return False
        if not where.contains(v):
            return False
    return True


def _check(config_cls, name, kind, is_tuple, value, build):
    """`build()` succeeds or raises ValueError naming `name`; an out-of-range number is refused."""
    try:
        build()
    except ValueError as err:
        assert name in str(err), f"{config_cls.__name__}.{name}={value!r}: {err}"
        if _in_range(config_cls, name, kind, is_tuple, value) is False:
            where = range_of(config_cls, name)
            expected = "finite" if where.describe() == "any value" else where.describe()
            assert f"{config_cls.__name__}.{name}=" in str(err) and expected in str(err), str(err)
        return
    assert _in_range(config_cls, name, kind, is_tuple, value) is not False, \
        f"{config_cls.__name__}.{name}={value!r} accepted outside {range_of(config_cls, name).describe()}"


def test_every_numeric_field_has_a_declared_range():
    configs = [*ENV_CONFIGS.values(), *AGENT_CONFIGS.values(), *LEVEL_CONFIGS.values(), RunConfig()]
    missing = [f"{type(c).__name__}.{name}" for c in configs
               for name, _, _ in _numeric_fields(c) if range_of(type(c), name) is None]
    assert not missing, missing


def test_defaults_and_registered_settings_validate():
    for env in hrljax.registered():
        for algo in algorithms():
            agent(algo)[0](**train_defaults(env, algo))  # raises on a bad registered value


@pytest.mark.parametrize("env", hrljax.registered())
@BOUNDED
@given(data=st.data())
def test_env_fields_work_or_name_the_field_and_range(env, data):
    name, kind, is_tuple = data.draw(st.sampled_from(_numeric_fields(ENV_CONFIGS[env])), label="field")
    value = data.draw(_values(kind, is_tuple), label="value")
    _check(type(ENV_CONFIGS[env]), name, kind, is_tuple, value, lambda: make_config(env, **{name: value}))


@pytest.mark.parametrize("algo", algorithms() + sorted(k for k, c in LEVEL_CONFIGS.items() if _numeric_fields(c)))
@BOUNDED
@given(data=st.data())
def test_agent_fields_work_or_name_the_field_and_range(algo, data):
    config = AGENT_CONFIGS[algo] if algo in AGENT_CONFIGS else LEVEL_CONFIGS[algo]
    name, kind, is_tuple = data.draw(st.sampled_from(_numeric_fields(config)), label="field")
    value = data.draw(_values(kind, is_tuple), label="value")
    _check(type(config), name, kind, is_tuple, value, lambda: dataclasses.replace(config, **{name: value}))


@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_env_overrides_on_the_command_line_work_or_name_the_field(data):
    env = data.draw(st.sampled_from(hrljax.registered()), label="env")
    name, kind, is_tuple = data.draw(st.sampled_from(_numeric_fields(ENV_CONFIGS[env])), label="field")
    value = data.draw(_values(kind, is_tuple), label="value")
    text = json.dumps(list(value) if isinstance(value, tuple) else value) if not isinstance(value, str) else value
    _check(type(ENV_CONFIGS[env]), name, kind, is_tuple, json.loads(text) if not isinstance(value, str) else value,
           lambda: RunConfig(env=env, env_overrides=(f"{name}={text}",)))


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_agent_and_run_flags_work_or_exit_2_naming_the_field(data, capsys):
    capsys.readouterr()  # one example's output at a time
    algo = data.draw(st.sampled_from(algorithms()), label="algo")
    config = data.draw(st.sampled_from([AGENT_CONFIGS[algo], RunConfig()]), label="config")
    fields = [f for f in _numeric_fields(config) if not f[2]]
    name, kind, _ = data.draw(st.sampled_from(fields), label="field")
    value = data.draw(_numbers(kind), label="value")
    try:
        parse(["--algo", algo, f"--{name.replace('_', '-')}", str(value)])
    except SystemExit as stop:
        assert stop.code == 2
        err = capsys.readouterr().err
        assert name in " ".join(err.replace("│", " ").split()) or name.replace("_", "-") in err, err
        return
    assert _in_range(type(config), name, kind, False, value) is not False, f"{name}={value!r} accepted"


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_level_flags_work_or_exit_2_naming_the_field(data, capsys):
    capsys.readouterr()  # one example's output at a time
    where = data.draw(st.sampled_from(sorted(k for k, c in LEVEL_CONFIGS.items() if _numeric_fields(c))),
                      label="level")
    algo, level = where.split(".")
    config = LEVEL_CONFIGS[where]
    name, kind, _ = data.draw(st.sampled_from([f for f in _numeric_fields(config) if not f[2]]), label="field")
    value = data.draw(_numbers(kind), label="value")
    try:
        run, agent_config = parse(["--algo", algo, f"--{level}.{name.replace('_', '-')}", str(value)])
    except SystemExit as stop:
        assert stop.code == 2
        err = " ".join(capsys.readouterr().err.replace("│", " ").split())
        assert name in err or name.replace("_", "-") in err, err
        return
    assert getattr(getattr(agent_config, level), name) == value
    assert _in_range(type(config), name, kind, False, value) is not False, f"{where}.{name}={value!r} accepted"
