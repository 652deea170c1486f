"""Fixed-seed parameters of every agent and hierarchy after two training chunks, against a record.

The record (`tests/agents/data/golden_params.npz`) was written by this file from the code as it
stood before the configs were composed and the modules split; a refactor that changes what any
agent computes changes a parameter here. Each case is tiny (a probe env, 8-wide networks, two
chunks of a few hundred steps), so the whole file costs seconds once compiled.

To re-record after a change that is meant to change the numbers (say why in the commit):
`HRLJAX_RECORD_GOLDEN=1 python -m pytest -q tests/agents/test_golden_params.py`.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib

import jax
import numpy as np
import pytest

import hrljax
from hrljax.agents.ddpg import DDPGConfig, DDPGLearnerConfig
from hrljax.agents.ddpg import make_train as ddpg_train
from hrljax.agents.dqn import DQNConfig
from hrljax.agents.dqn import make_train as dqn_train
from hrljax.agents.hrl.hiro import DQNManagerConfig, TD3ManagerConfig
from hrljax.agents.hrl.select import HPPO_LEARNER, SelectConfig, make_select_train
from hrljax.agents.ppo import PPOConfig
from hrljax.agents.ppo import make_train as ppo_train
from hrljax.agents.qlearning import QLearningConfig
from hrljax.agents.qlearning import make_train as qlearning_train
from hrljax.agents.registry import agent
from hrljax.agents.td3 import TD3Config
from tests.agents.test_select import WORKERS, SignProbe

RECORD = pathlib.Path(__file__).parent / "data" / "golden_params.npz"
NET = dict(actor_hidden=(8, 8), critic_hidden=(8, 8))
OFF = dict(num_envs=2, total_steps=800, chunk_steps=400, learning_starts=100, batch_size=16,
           buffer_size=1_000, **NET)
RTOL, ATOL = 1e-5, 1e-6
"""Float tolerance: the same program on another CPU's vector width may round differently."""
HIRO = dict(num_envs=2, segment_steps=5, total_steps=800, chunk_steps=400)
HIRO_LEVEL = dict(learning_starts=100, batch_size=16, buffer_size=1_000, **NET)
"""Both levels' settings; a learned manager also makes one update per decision."""


def _cases():
    """name -> () -> Trainer; each builds its config and env only when run."""
    cases = {
        "ddpg": lambda: ddpg_train(DDPGConfig(**OFF), hrljax.make("probe_obs_action")),
        "td3": lambda: ddpg_train(TD3Config(**OFF), hrljax.make("probe_obs_action")),
        "ppo": lambda: ppo_train(PPOConfig(num_envs=2, num_steps=32, total_steps=128, chunk_steps=64,
                                           update_epochs=2, num_minibatches=2, actor_hidden=(8, 8),
                                           critic_hidden=(8, 8)), hrljax.make("probe_obs_action")),
        "dqn": lambda: dqn_train(DQNConfig(num_envs=2, total_steps=800, chunk_steps=400, learning_starts=100,
                                           batch_size=16, buffer_size=1_000, hidden=(8, 8)),
                                 hrljax.make("mountain_car")),
        "qlearning": lambda: qlearning_train(QLearningConfig(num_envs=2, total_steps=800, chunk_steps=400),
                                             hrljax.make("mountain_car")),
        "select_ddpg": lambda: make_select_train(SelectConfig(
            chunk_steps=40, total_steps=80,
            learner=DDPGLearnerConfig(learning_starts=10, batch_size=8, buffer_size=100, **NET)), SignProbe(), WORKERS),
        "select_ppo": lambda: make_select_train(SelectConfig(
            chunk_steps=32, total_steps=64,
            learner=dataclasses.replace(HPPO_LEARNER, num_steps=16, num_minibatches=2, update_epochs=2, **NET)),
            SignProbe(), WORKERS),
    }
    for algo in ("hiro", "hiro_dqn", "hiro_frozen", "hiro_random", "hiro_pheromone", "hiro_blend"):
        cases[algo] = (lambda a: lambda: _hiro(a, "probe_goal"))(algo)
    return cases


def _hiro(algo: str, env: str):
    """The registered hierarchy `algo`'s trainer on `env`: `HIRO`, and `HIRO_LEVEL` on each level
    that learns."""
    config_class, make_train = agent(algo)
    default = config_class()
    manager = default.manager
    if isinstance(manager, TD3ManagerConfig):
        manager = dataclasses.replace(manager, updates_per_step=1, **HIRO_LEVEL)
    elif isinstance(manager, DQNManagerConfig):
        manager = dataclasses.replace(manager, learning_starts=100, batch_size=16, buffer_size=1_000,
                                      updates_per_step=1, hidden=NET["critic_hidden"])
    config = config_class(**HIRO, worker=dataclasses.replace(default.worker, **HIRO_LEVEL), manager=manager)
    return make_train(config, hrljax.make(env))


CASES = _cases()


def _params_after_two_chunks(name: str) -> dict[str, np.ndarray]:
    """Every float leaf of the run's state after `init(PRNGKey(0))` and two chunks, keyed by path."""
    trainer = CASES[name]()
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    chunk = jax.jit(trainer.chunk)
    for _ in range(2):
        state, _ = chunk(state)
    leaves = jax.tree_util.tree_leaves_with_path(state)
    return {f"{name}{jax.tree_util.keystr(path)}": np.asarray(leaf) for path, leaf in leaves
            if np.issubdtype(np.asarray(leaf).dtype, np.floating)}


@pytest.mark.parametrize("name", sorted(CASES))
def test_parameters_equal_the_record(name):
    got = _params_after_two_chunks(name)
    if os.environ.get("HRLJAX_RECORD_GOLDEN") == "1":
        old = dict(np.load(RECORD)) if RECORD.exists() else {}
        old = {k: v for k, v in old.items() if not k.startswith(f"{name}.") and not k.startswith(f"{name}[")}
        RECORD.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(RECORD, **old, **got)
        pytest.skip(f"recorded {len(got)} leaves of {name}")
    want = {k: v for k, v in np.load(RECORD).items() if k.startswith(name + ".") or k.startswith(name + "[")}
    assert want, f"no record for {name!r} in {RECORD}"
    assert len(got) == len(want), f"{name}: {len(got)} float leaves, the record has {len(want)}"
    if got.keys() == want.keys():
        for key in want:
            np.testing.assert_allclose(got[key], want[key], rtol=RTOL, atol=ATOL, err_msg=key)
        return
    # A refactor may rename or regroup the state's fields: match every recorded leaf to an unused one.
    unused = list(got.values())
    for key, value in want.items():
        match = next((i for i, v in enumerate(unused) if v.shape == value.shape
                      and np.allclose(v, value, rtol=RTOL, atol=ATOL)), None)
        assert match is not None, f"{name}: no leaf of the new state equals the recorded {key}"
        unused.pop(match)
