"""Hierarchy configs in the flat form runs saved before the hierarchies held their levels' configs.

Such a `config.json` holds one flat `HIROConfig` (both levels' learner settings once, a
`manager` name, `manager_*` and `dqn_*`/`pheromone_*` fields) or one flat `SelectConfig` (the
DDPG manager's fields bare, the PPO manager's under `ppo_lr`, `num_segments`, …). `from_flat`
builds today's nested config with the same values, so such a run loads, resumes and evaluates
as it trained (`hrljax.agents.runs.load_run`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

from hrljax.agents.ddpg.train import DDPGLearnerConfig
from hrljax.agents.hrl.hiro import HIROConfig
from hrljax.agents.hrl.hiro_managers import (
    DQNManagerConfig,
    PheromoneManagerConfig,
    RandomManagerConfig,
    TD3ManagerConfig,
    manager_kind,
)
from hrljax.agents.hrl.select import HPPO_LEARNER, SelectConfig
from hrljax.agents.td3 import TD3LearnerConfig

HIRO_FLAT = dict(
    manager="td3", num_envs=16, total_steps=1_000_000, chunk_steps=8_000, segment_steps=10, learning_starts=10_000,
    worker_pretrain_steps=0, freeze_worker_at=None, manager_reward_scale=1.0, manager_preact_penalty=0.0,
    scale_inputs=False, correction=True, correction_samples=8, batch_size=64, buffer_size=100_000,
    manager_buffer_size=None, gamma=0.99, tau=0.005, actor_lr=1e-4, critic_lr=1e-3, actor_hidden=(128, 128),
    critic_hidden=(128, 128), twin_critics=True, policy_delay=2, target_noise=0.2, target_noise_clip=0.5,
    exploration_noise=0.1, exploration_decay_steps=0, exploration_noise_final=0.0, updates_per_step=4,
    manager_updates=4, dqn_grid=11, dqn_epsilon_steps=100_000, dqn_target_every=100, pheromone_top_k=5,
    blend_decay_steps=200_000)
"""The flat `HIROConfig`'s fields and defaults (what a saved field the run predates took)."""

SELECT_FLAT = dict(
    num_envs=1, total_steps=100_000, chunk_steps=1_000, segment_steps=1, manager="ddpg", preferences=None,
    gamma=0.99, actor_hidden=None, critic_hidden=None, learning_starts=10_000, batch_size=100,
    buffer_size=1_000_000, actor_lr=1e-3, critic_lr=1e-3, tau=0.005, exploration_noise=0.1, updates_per_segment=1,
    ppo_lr=2.5e-4, num_segments=128, update_epochs=4, num_minibatches=4, clip_eps=0.2, gae_lambda=0.95,
    vf_coef=0.5, ent_coef=0.01, max_grad_norm=0.5, clip_value=True, normalise_advantage=True)
"""The flat `SelectConfig`'s fields and defaults; `HDDPGConfig` and `HPPOConfig` add `workers_dir`."""


def is_flat(config_cls: type, values: dict) -> bool:
    """Whether `values` (a saved agent config) is the flat form of the hierarchy `config_cls`."""
    if issubclass(config_cls, HIROConfig):
        return "worker" not in values
    if issubclass(config_cls, SelectConfig):
        return "learner" not in values
    return False


def _tuples(values: dict) -> dict:
    return {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}


def _filled(config_cls: type, values: dict, flat: dict, own: tuple[str, ...] = ()) -> dict:
    unknown = sorted(set(values) - set(flat) - set(own))
    if unknown:
        raise ValueError(f"a flat {config_cls.__name__} saved with fields {unknown} that no flat config had; "
                         "this config.json is neither today's nested config nor the flat one")
    return {**flat, **_tuples(values)}


def _hiro_manager(v: dict, common: dict, exploration: dict) -> Any:
    starts = v["learning_starts"] + v["worker_pretrain_steps"]
    buffer = v["buffer_size"] if v["manager_buffer_size"] is None else v["manager_buffer_size"]
    kind = v["manager"]
    if kind == "td3":
        return TD3ManagerConfig(**common, **exploration, learning_starts=starts, buffer_size=buffer,
                                updates_per_step=v["manager_updates"], reward_scale=v["manager_reward_scale"],
                                preact_penalty=v["manager_preact_penalty"], correction=v["correction"],
                                correction_samples=v["correction_samples"])
    if kind == "dqn":
        return DQNManagerConfig(learning_starts=starts, batch_size=v["batch_size"], buffer_size=buffer,
                                updates_per_step=v["manager_updates"], gamma=v["gamma"], lr=v["critic_lr"],
                                hidden=v["critic_hidden"], grid=v["dqn_grid"], epsilon_steps=v["dqn_epsilon_steps"],
                                target_every=v["dqn_target_every"], reward_scale=v["manager_reward_scale"])
    if kind == "random":
        return RandomManagerConfig()
    if kind in ("pheromone", "blend"):
        return PheromoneManagerConfig(top_k=v["pheromone_top_k"],
                                      blend_decay_steps=v["blend_decay_steps"] if kind == "blend" else None)
    raise ValueError(f"a flat HIRO config saved manager={kind!r}; expected td3, dqn, random, pheromone or blend")


def _hiro(config_cls: type, values: dict) -> HIROConfig:
    v = _filled(config_cls, values, HIRO_FLAT)
    common = {k: v[k] for k in ("batch_size", "gamma", "tau", "actor_lr", "critic_lr", "actor_hidden",
                                "critic_hidden", "twin_critics", "policy_delay", "target_noise", "target_noise_clip",
                                "exploration_noise")}
    decays = v["exploration_decay_steps"] > 0  # 0: a constant std, whatever the final one
    exploration = dict(exploration_noise_final=v["exploration_noise_final"] if decays else None,
                       exploration_decay_steps=v["exploration_decay_steps"] if decays else None)
    worker = TD3LearnerConfig(**common, **exploration, learning_starts=v["learning_starts"],
                              buffer_size=v["buffer_size"], updates_per_step=v["updates_per_step"])
    manager = _hiro_manager(v, common, exploration)
    expected = manager_kind(config_cls().manager)
    if manager_kind(manager) != expected:
        raise ValueError(f"a flat {config_cls.__name__} saved manager={v['manager']!r}, which is not the "
                         f"{expected!r} manager that {config_cls.__name__} holds")
    return config_cls(num_envs=v["num_envs"], total_steps=v["total_steps"], chunk_steps=v["chunk_steps"],
                      segment_steps=v["segment_steps"], freeze_worker_at=v["freeze_worker_at"],
                      scale_inputs=v["scale_inputs"], worker=worker, manager=manager)


def _select(config_cls: type, values: dict) -> SelectConfig:
    own = tuple(f.name for f in dataclasses.fields(config_cls) if f.name == "workers_dir")
    v = _filled(config_cls, values, SELECT_FLAT, own)
    if v["manager"] == "ddpg":
        learner: Any = DDPGLearnerConfig(
            learning_starts=v["learning_starts"], batch_size=v["batch_size"], buffer_size=v["buffer_size"],
            gamma=v["gamma"], tau=v["tau"], actor_lr=v["actor_lr"], critic_lr=v["critic_lr"],
            actor_hidden=v["actor_hidden"] or (256, 256), critic_hidden=v["critic_hidden"] or (256, 256),
            exploration_noise=v["exploration_noise"], updates_per_step=v["updates_per_segment"])
    elif v["manager"] == "ppo":
        learner = dataclasses.replace(
            HPPO_LEARNER, lr=v["ppo_lr"], num_steps=v["num_segments"], update_epochs=v["update_epochs"],
            num_minibatches=v["num_minibatches"], clip_eps=v["clip_eps"], gae_lambda=v["gae_lambda"],
            vf_coef=v["vf_coef"], ent_coef=v["ent_coef"], max_grad_norm=v["max_grad_norm"],
            clip_value=v["clip_value"], normalise_advantage=v["normalise_advantage"], gamma=v["gamma"],
            actor_hidden=v["actor_hidden"] or (64, 64), critic_hidden=v["critic_hidden"] or (64, 64))
    else:
        raise ValueError(f"a flat {config_cls.__name__} saved manager={v['manager']!r}; expected 'ddpg' or 'ppo'")
    return config_cls(num_envs=v["num_envs"], total_steps=v["total_steps"], chunk_steps=v["chunk_steps"],
                      segment_steps=v["segment_steps"], preferences=v["preferences"], learner=learner,
                      **{k: v[k] for k in own if k in v})


def from_flat(config_cls: type, values: dict) -> Any:
    """Today's `config_cls` (a `HIROConfig` or `SelectConfig` subclass) with the values of its flat
    form `values` (missing fields: the flat config's defaults). ValueError names a field no flat
    config had, or a manager that is not `config_cls`'s."""
    if issubclass(config_cls, HIROConfig):
        return _hiro(config_cls, values)
    if issubclass(config_cls, SelectConfig):
        return _select(config_cls, values)
    raise ValueError(f"{config_cls.__name__} has no flat form")


def _flat_fields(config_cls: type) -> dict:
    if issubclass(config_cls, HIROConfig):
        return HIRO_FLAT
    if issubclass(config_cls, SelectConfig):
        return SELECT_FLAT
    return {}


def flat_defaults(config_cls: type) -> dict:
    """What the flat form of hierarchy `config_cls` set apart from the flat base config's
    defaults: its manager's name (and `hiro_frozen`'s threshold)."""
    if issubclass(config_cls, HIROConfig):
        default = config_cls()
        return {"manager": manager_kind(default.manager), "freeze_worker_at": default.freeze_worker_at}
    if issubclass(config_cls, SelectConfig):
        return {"manager": config_cls().manager_kind}
    return {}


def field_default(config_cls: type, name: str) -> tuple[bool, Any]:
    """`(known, default)` of an override name for `with_overrides`: a field of `config_cls`, a
    level's field `level.field`, or a field only the flat form of a hierarchy had."""
    top = {f.name: f.default for f in dataclasses.fields(config_cls)}
    level, dot, rest = name.partition(".")
    if dot and dataclasses.is_dataclass(top.get(level)):
        inner = {f.name: getattr(top[level], f.name) for f in dataclasses.fields(top[level])}
        return (rest in inner), inner.get(rest)
    if name in top:
        return True, top[name]
    flat = _flat_fields(config_cls)
    return (name in flat), flat.get(name)


def with_overrides(config_cls: type, overrides: dict, **base: Any) -> Any:
    """`config_cls(**base)` with `overrides` (name → value): a dotted name sets a level's field
    (`worker.critic_lr`), a bare one a top-level field; for a hierarchy, a name only its flat form
    had keeps that meaning (`critic_lr`: both levels' critic rate, `manager_updates`: the manager's
    updates per decision), as scripts and records written against the flat config spell them."""
    top = {f.name for f in dataclasses.fields(config_cls)}
    legacy = {k: v for k, v in overrides.items() if "." not in k and k not in top}
    plain = {k: v for k, v in overrides.items() if "." not in k and k in top}
    if legacy:
        config = from_flat(config_cls, {**flat_defaults(config_cls), **base, **plain, **legacy})
    else:
        config = config_cls(**base, **plain)
    for name, value in overrides.items():
        if "." in name:
            level, _, field = name.partition(".")
            config = dataclasses.replace(config, **{level: dataclasses.replace(getattr(config, level), **{field: value})})
    return config
