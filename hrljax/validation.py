"""One check for every config field: its type, finiteness and declared range.

Every env config and agent config calls `validate(self)` first in its `__post_init__`, so a
bad value from Python, `hrljax.make(name, **overrides)`, `--env-overrides` or an agent flag
fails at construction with `ValueError("<Config>.<field>=<value>: must be ...")`, never deep
inside a compiled program. Each config's own `__post_init__` then checks what spans several
fields (`chunk_steps` a multiple of `num_envs`, shares that add up to at most 1). A field that
holds another config (a hierarchy's levels) must be of its declared config type; that config
checked its own fields when it was built.

A field's range is `RANGES[f"{Config}.{field}"]` if given, else `RANGES[field]` (one meaning
per name across configs: `gamma` is always a discount in [0, 1]). Every `int` and `float`
field of a registered config has one (`tests/test_config_validation.py` checks it); a
`float` field without a bound only needs to be finite. Integer counts stop at `INT_MAX`:
step counters, buffer indices and shapes are int32 inside the compiled programs.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import types
import typing
from typing import Any

INT_MAX = 2**31 - 1
"""Largest integer a count may take (int32 counters and indices in the compiled programs)."""


@dataclasses.dataclass(frozen=True)
class Range:
    """A closed or half-open interval of allowed values.

    Args:
      low, high: bounds (None: unbounded on that side).
      low_open, high_open: exclude the bound itself.
    """

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False

    def contains(self, value: float) -> bool:
        """Whether `value` lies in the interval (NaN never does)."""
        if math.isnan(value):
            return False
        if self.low is not None and (value <= self.low if self.low_open else value < self.low):
            return False
        return self.high is None or (value < self.high if self.high_open else value <= self.high)

    def describe(self) -> str:
        """`"in (0, 1]"`, `"> 0"`, `">= 1"` or `"any value"`."""
        if self.low is not None and self.high is not None:
            return f"in {'(' if self.low_open else '['}{_num(self.low)}, {_num(self.high)}{')' if self.high_open else ']'}"
        if self.low is not None:
            return f"{'>' if self.low_open else '>='} {_num(self.low)}"
        if self.high is not None:
            return f"{'<' if self.high_open else '<='} {_num(self.high)}"
        return "any value"


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else repr(float(x))


POSITIVE = Range(0.0, low_open=True)
NONNEGATIVE = Range(0.0)
UNIT = Range(0.0, 1.0)
UNIT_OPEN_LOW = Range(0.0, 1.0, low_open=True)
ANY = Range()
COUNT = Range(1, INT_MAX)
COUNT0 = Range(0, INT_MAX)

RANGES: dict[str, Range] = {
    # envs
    "episode_length": COUNT, "n_frames": Range(1, 1000), "success_steps": COUNT,
    "force": POSITIVE, "gravity": NONNEGATIVE, "scale": POSITIVE, "start_range": NONNEGATIVE,
    "step_size": POSITIVE, "target_range": UNIT_OPEN_LOW, "reward_scale": ANY,
    "arm_speed": POSITIVE, "base_speed": POSITIVE, "base_turn": POSITIVE, "base_reach": POSITIVE,
    "stow_gain": POSITIVE, "touch_margin": NONNEGATIVE, "avoid_weight": NONNEGATIVE,
    "touch_penalty": NONNEGATIVE, "apple_bonus": NONNEGATIVE, "human_yield_gap": NONNEGATIVE,
    "human_speed_min": NONNEGATIVE, "human_speed_max": NONNEGATIVE,
    "tau_o": POSITIVE, "tau_s": POSITIVE, "p_o": NONNEGATIVE, "p_s": NONNEGATIVE,
    "obstacle_speed_max": NONNEGATIVE, "blocked_share": UNIT, "beside_share": UNIT,
    "reward_margin": NONNEGATIVE, "obs_lags": Range(1, 100_000),
    # the control plants and scenarios (times in s; a scenario holds duration / dt steps)
    "ControlConfig.duration": Range(0.0, 3600.0, low_open=True), "ControlConfig.dt": Range(0.0, 10.0, low_open=True),
    "ControlConfig.substeps": Range(1, 1000), "du_weight": NONNEGATIVE, "ControlConfig.gain": POSITIVE,
    "ControlConfig.tau": POSITIVE, "zeta": NONNEGATIVE, "dead_time": NONNEGATIVE,
    "max_dead_time": Range(0.0, 100.0), "ControlConfig.noise": NONNEGATIVE, "setpoint": ANY,
    "setpoint_low": ANY, "setpoint_high": ANY, "event_time_low": NONNEGATIVE,
    "event_time_high": NONNEGATIVE, "disturbance_low": ANY, "disturbance_high": ANY,
    # the house navigation env (distances in m)
    "n_beams": Range(1, 360), "goal_radius": Range(0.0, 2.0, low_open=True, high_open=True),
    "min_goal_distance": NONNEGATIVE, "max_goal_distance": POSITIVE, "furniture_shift": Range(0.0, 1.5),
    "door_shut": UNIT,
    "integral_limit": POSITIVE, "pid_gains": NONNEGATIVE, "initial_gains": NONNEGATIVE,
    # agents: sizes and schedules
    "num_envs": COUNT, "num_steps": COUNT, "total_steps": COUNT, "chunk_steps": COUNT,
    "learning_starts": COUNT0, "batch_size": COUNT, "buffer_size": COUNT,
    "updates_per_step": COUNT, "policy_delay": COUNT,
    "segment_steps": COUNT, "update_epochs": COUNT, "num_minibatches": COUNT,
    "target_update_every": COUNT, "correction_samples": COUNT0,
    "exploration_decay_steps": COUNT0,
    "blend_decay_steps": COUNT, "top_k": COUNT, "grid": Range(2, 1000), "epsilon_steps": COUNT,
    "target_every": COUNT, "actor_hidden": COUNT, "critic_hidden": COUNT, "hidden": COUNT,
    "buckets": Range(1, 10_000),
    # agents: rates and coefficients
    "gamma": UNIT, "tau": UNIT, "DQNConfig.tau": UNIT_OPEN_LOW, "gae_lambda": UNIT,
    "actor_lr": POSITIVE, "critic_lr": POSITIVE, "lr": POSITIVE, "adam_eps": POSITIVE,
    "exploration_noise": NONNEGATIVE, "exploration_noise_final": NONNEGATIVE,
    "target_noise": NONNEGATIVE, "target_noise_clip": NONNEGATIVE, "clip_eps": POSITIVE,
    "vf_coef": NONNEGATIVE, "ent_coef": NONNEGATIVE, "max_grad_norm": POSITIVE,
    "epsilon_start": UNIT, "epsilon_end": UNIT, "exploration_fraction": UNIT, "alpha": UNIT_OPEN_LOW,
    "init_log_std": Range(-20.0, 2.0), "initial_q": ANY, "preferences": POSITIVE,
    "freeze_worker_at": ANY, "preact_penalty": NONNEGATIVE,
    # the command line's run options (`hrljax.runner.RunConfig`); eval keys use seed + 1
    "RunConfig.seed": Range(0, INT_MAX - 1), "num_seeds": COUNT, "checkpoint_every": COUNT,
    "max_checkpoints": COUNT, "eval_every": COUNT0, "eval_episodes": COUNT,
}
"""Allowed values per field name (`"<Config>.<field>"` keys override the name's entry); for a
tuple field, the range of each item."""


def range_of(config_cls: type, name: str) -> Range | None:
    """The declared range of field `name` of `config_cls` (None when it has none)."""
    for cls in config_cls.__mro__:
        if f"{cls.__name__}.{name}" in RANGES:
            return RANGES[f"{cls.__name__}.{name}"]
    return RANGES.get(name)


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _kinds(hint: Any) -> tuple[tuple, bool]:
    """`(accepted types, whether None is allowed)` for a field's type hint."""
    args = typing.get_args(hint) if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union else (hint,)
    optional = type(None) in args
    kinds = tuple(a for a in args if a is not type(None))
    return kinds, optional


def _fail(config: Any, name: str, value: Any, expected: str) -> ValueError:
    return ValueError(f"{type(config).__name__}.{name}={value!r}: must be {expected}")


def _check_number(config: Any, name: str, value: Any, kind: type, where: Range | None, whole: Any,
                  item: bool = False) -> None:
    """Raises for one number of field `name` (with `item`, one item of the tuple `whole`); NumPy
    scalars count as the Python numbers they hold."""
    expect = ("integers" if item else "an integer") if kind is int else ("finite numbers" if item else "a finite number")
    if where is not None and where != ANY:
        expect += f" {where.describe()}"
    bad = (isinstance(value, bool) or not isinstance(value, numbers.Integral if kind is int else numbers.Real)
           or (kind is float and not math.isfinite(value)) or (where is not None and not where.contains(value)))
    if bad:
        raise _fail(config, name, whole, expect)


def validate(config: Any) -> None:
    """Checks every field of the dataclass instance `config` against its type hint and range.

    Raises:
      ValueError: `"<Config>.<field>=<value>: must be <expectation>"` for the first bad field:
        a value of another type, a non-finite float, a number or tuple item outside its range.
    """
    cls = type(config)
    for field in dataclasses.fields(config):
        value = getattr(config, field.name)
        kinds, optional = _kinds(_hints(cls)[field.name])
        if value is None:
            if not optional:
                raise _fail(config, field.name, value, "set (None is not allowed)")
            continue
        where = range_of(cls, field.name)
        kind = next((k for k in kinds if k in (int, float)), None)
        if kind is not None:
            _check_number(config, field.name, value, kind, where, value)
            continue
        tuple_kind = next((k for k in kinds if k is tuple or typing.get_origin(k) is tuple), None)
        if tuple_kind is not None:
            if not isinstance(value, (tuple, list)):
                raise _fail(config, field.name, value, "a tuple")
            item = (typing.get_args(tuple_kind) or (int,))[0]
            if item not in (int, float):
                continue
            for v in value:
                _check_number(config, field.name, v, float if item is float else int, where, tuple(value), True)
            continue
        nested = tuple(k for k in kinds if dataclasses.is_dataclass(k))
        if nested:  # a level's config validated itself when it was built
            if not isinstance(value, nested):
                raise _fail(config, field.name, value, "a " + " or ".join(k.__name__ for k in nested))
            continue
        if bool in kinds and not isinstance(value, bool):
            raise _fail(config, field.name, value, "True or False")
        if str in kinds and not isinstance(value, str):
            raise _fail(config, field.name, value, "a string")
