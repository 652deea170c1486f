"""Runs saved before the hierarchies held their levels' configs: their flat `config.json` agent
fields load as today's nested configs with the same values (`hrljax.agents.hrl.flat`)."""

from __future__ import annotations

import dataclasses
import json

import pytest

from hrljax.agents.ddpg import DDPGLearnerConfig
from hrljax.agents.hrl.hiro import (
    DQNManagerConfig,
    HIROBlendConfig,
    HIROConfig,
    HIRODQNConfig,
    PheromoneManagerConfig,
    TD3ManagerConfig,
)
from hrljax.agents.hrl.pretrained import HDDPGConfig, HPPOConfig
from hrljax.agents.hrl.select import HPPO_LEARNER
from hrljax.agents.runs import agent_config
from hrljax.agents.td3 import TD3LearnerConfig

OLD_HIRO = """{"manager": "td3", "num_envs": 8, "total_steps": 4000, "chunk_steps": 800, "segment_steps": 5,
 "learning_starts": 200, "worker_pretrain_steps": 100, "freeze_worker_at": 70.0, "manager_reward_scale": 0.1,
 "manager_preact_penalty": 0.01, "scale_inputs": true, "correction": false, "correction_samples": 3,
 "batch_size": 16, "buffer_size": 512, "manager_buffer_size": 300, "gamma": 0.9, "tau": 0.01,
 "actor_lr": 0.001, "critic_lr": 0.002, "actor_hidden": [8], "critic_hidden": [8, 8], "twin_critics": true,
 "policy_delay": 2, "target_noise": 0.2, "target_noise_clip": 0.5, "exploration_noise": 0.2,
 "exploration_decay_steps": 1000, "exploration_noise_final": 0.05, "updates_per_step": 2, "manager_updates": 3,
 "dqn_grid": 11, "dqn_epsilon_steps": 100000, "dqn_target_every": 100, "pheromone_top_k": 5,
 "blend_decay_steps": 200000}"""
"""A `config.json` agent entry of a HIRO run as the flat config wrote it."""


def test_a_flat_hiro_config_loads_with_every_value_on_its_level():
    config = agent_config("hiro_frozen", json.loads(OLD_HIRO))
    shared = dict(batch_size=16, gamma=0.9, tau=0.01, actor_lr=1e-3, critic_lr=2e-3, actor_hidden=(8,),
                  critic_hidden=(8, 8), exploration_noise=0.2, exploration_decay_steps=1000,
                  exploration_noise_final=0.05)
    assert config.worker == TD3LearnerConfig(**shared, learning_starts=200, buffer_size=512, updates_per_step=2)
    # the manager started after the worker's pretraining, held its own buffer, updated per segment
    assert config.manager == TD3ManagerConfig(**shared, learning_starts=300, buffer_size=300, updates_per_step=3,
                                              reward_scale=0.1, preact_penalty=0.01, correction=False,
                                              correction_samples=3)
    assert (config.num_envs, config.total_steps, config.chunk_steps, config.segment_steps) == (8, 4000, 800, 5)
    assert config.freeze_worker_at == 70.0 and config.scale_inputs


def test_flat_fields_a_run_predates_take_the_flat_defaults_and_a_constant_std_stays_constant():
    config = agent_config("hiro", {"manager": "td3", "total_steps": 4000})
    assert config == HIROConfig(total_steps=4000)
    dqn = agent_config("hiro_dqn", {"manager": "dqn", "critic_hidden": [8], "critic_lr": 3e-3, "dqn_grid": 5,
                                    "manager_updates": 1})
    assert dqn.manager == DQNManagerConfig(hidden=(8,), lr=3e-3, grid=5, updates_per_step=1)
    blend = agent_config("hiro_blend", {"manager": "blend", "blend_decay_steps": 500, "pheromone_top_k": 3})
    assert blend == HIROBlendConfig(manager=PheromoneManagerConfig(top_k=3, blend_decay_steps=500))


def test_flat_selector_configs_load_as_their_learner():
    hddpg = agent_config("hddpg", {"manager": "ddpg", "num_envs": 16, "chunk_steps": 1600, "batch_size": 128,
                                   "actor_hidden": [128, 128], "updates_per_segment": 2, "workers_dir": "w"})
    assert hddpg == HDDPGConfig(num_envs=16, chunk_steps=1600, workers_dir="w", learner=DDPGLearnerConfig(
        batch_size=128, actor_hidden=(128, 128), updates_per_step=2))
    hppo = agent_config("hppo", {"manager": "ppo", "num_envs": 16, "chunk_steps": 1600, "num_segments": 64,
                                 "ppo_lr": 1e-3, "workers_dir": "w"})
    assert hppo == HPPOConfig(num_envs=16, chunk_steps=1600, workers_dir="w",
                              learner=dataclasses.replace(HPPO_LEARNER, num_steps=64, lr=1e-3))


def test_a_flat_config_that_names_another_manager_or_an_unknown_field_is_refused():
    with pytest.raises(ValueError, match="'dqn'.*HIROConfig holds"):
        agent_config("hiro", {"manager": "dqn"})
    with pytest.raises(ValueError, match=r"\['oracle'\]"):
        agent_config("hiro", {"manager": "td3", "oracle": 1})
    # today's nested form is read as it is, not converted
    assert agent_config("hiro_dqn", {"worker": {"batch_size": 8}}) == HIRODQNConfig(
        worker=TD3LearnerConfig(batch_size=8))
