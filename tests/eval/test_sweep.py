"""Evaluation sweeps: exact clean points, attacks that hurt a trained probe agent, one trace per
family, and the `make sweep` CLI over run directories."""

from __future__ import annotations

import functools
import json
import os
import pathlib
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hrljax
from hrljax.agents.common.acting import EpisodeStats, evaluate
from hrljax.agents.hrl.flat import with_overrides
from hrljax.agents.hrl.protocol import Manager, no_learning
from hrljax.agents.hrl.rollout import HierarchyState, Worker, make_segment
from hrljax.agents.registry import agent
from hrljax.agents.runs import LoadedRun, load_run, without_buffers
from hrljax.envs.wrappers import TimeLimit, VmapWrapper, Wrapper
from hrljax.eval import sweep as sw
from hrljax.io.runs import find_runs
from hrljax.runner import train
from hrljax.train import parse

TINY_DDPG = dict(num_envs=4, total_steps=4_800, chunk_steps=1_200, learning_starts=200, batch_size=32,
                 buffer_size=2_000, gamma=0.9, actor_lr=3e-3, critic_lr=3e-3, tau=0.05, actor_hidden=(32, 32),
                 critic_hidden=(32, 32), updates_per_step=2)
TINY_HIRO = dict(num_envs=4, segment_steps=5, total_steps=800, chunk_steps=400, learning_starts=200,
                 batch_size=16, buffer_size=512, actor_hidden=(8,), critic_hidden=(8,))
"""Both levels' settings in the flat spelling `with_overrides` reads (each learned level gets them)."""


def _loaded(env, algo, config, state=None, seeds=1) -> LoadedRun:
    trainer = agent(algo)[1](config, env)
    if state is None:
        state = jax.jit(jax.vmap(trainer.init))(jax.random.split(jax.random.PRNGKey(0), seeds))
    return LoadedRun(pathlib.Path("."), env.name, algo, config, env, trainer, state, 0)


@functools.cache
def _trained_probe() -> LoadedRun:
    """DDPG trained on probe_obs_action (right answer a = sign(obs), worth 0.5), 2 seeds."""
    env = hrljax.make("probe_obs_action")
    config = agent("ddpg")[0](**TINY_DDPG)
    trainer = agent("ddpg")[1](config, env)
    state, _ = jax.jit(jax.vmap(trainer.train))(jax.random.split(jax.random.PRNGKey(0), 2))
    return LoadedRun(pathlib.Path("."), env.name, "ddpg", config, env, trainer, state, 0)


def _by_point(rows, attack, value):
    return np.mean([r["mean_return"] for r in rows if r["attack"] == attack and r["value"] == value])


def test_fgsm_hurts_a_trained_probe_agent_more_than_noise_of_the_same_eps():
    run = _trained_probe()
    rows = sw.sweep(run, sw.SweepConfig(epsilons=(0.0, 0.25), episodes=512, families=("noise", "fgsm_worker")))
    clean = _by_point(rows, "noise", 0.0)
    assert clean > 0.4  # it learned a ≈ sign(obs): a random policy scores 0
    noise = _by_point(rows, "noise", 0.25)
    # ε·range = 0.5: FGSM flips every |obs| < 0.5 (expected loss 0.25), noise about 1 in 6 of them (0.04)
    assert _by_point(rows, "fgsm_untargeted", 0.25) < noise - 0.1
    assert _by_point(rows, "fgsm_targeted", 0.25) < noise - 0.1
    assert noise > clean - 0.1


def _assert_clean(res, p, clean, point):
    """Point `p` of `res` is the clean evaluation: the same episodes (lengths, successes
    exactly) and returns equal up to float32 rounding — the attacked observation is the clean one
    bit for bit at ε = 0 (tests/eval/test_attacks.py), but XLA may fuse the policy's arithmetic
    differently inside the vmapped sweep program."""
    np.testing.assert_array_equal(res.lengths[:, p], np.asarray(clean.lengths), err_msg=str(point))
    np.testing.assert_array_equal(res.success[:, p], np.asarray(clean.success), err_msg=str(point))
    np.testing.assert_allclose(res.returns[:, p], np.asarray(clean.returns), rtol=1e-6, atol=1e-6,
                               err_msg=str(point))


def test_eps_zero_points_equal_clean_evaluation_flat():
    run = _trained_probe()
    state = without_buffers(run.state, batch_dims=1)
    key = jax.random.PRNGKey(sw.SweepConfig.seed)
    config = sw.SweepConfig(epsilons=(0.0, 0.1), episodes=64, families=("noise", "fgsm_worker"))
    clean = jax.vmap(lambda s: evaluate(run.env, run.trainer.act, s, key, 64))(run.state)
    for family in sw.families(run, config):
        res = sw.run_family(family, state, key)
        for p, point in enumerate(family.rows):
            if point["value"] == 0.0:
                _assert_clean(res, p, clean, point)
            else:
                assert not np.allclose(res.returns[:, p], clean.returns)


def test_eps_zero_points_equal_clean_evaluation_hierarchy():
    env = hrljax.make("probe_goal")
    run = _loaded(env, "hiro", with_overrides(agent("hiro")[0], TINY_HIRO), seeds=2)
    state = run.state
    key = jax.random.PRNGKey(3)
    clean = jax.vmap(lambda s: run.trainer.evaluate(s, key, 16))(state)
    config = sw.SweepConfig(epsilons=(0.0, 0.2), episodes=16)
    names = []
    for family in sw.families(run, config):
        names.append(family.name)
        res = sw.run_family(family, state, key)
        for p, point in enumerate(family.rows):
            if point["value"] == 0.0:
                _assert_clean(res, p, clean, point)
    assert names == ["noise", "fgsm_manager", "fgsm_worker"]  # probe_goal has no scale / start range


def test_deterministic_managers_get_no_manager_fgsm():
    env = hrljax.make("probe_goal")
    for algo in ("hiro_random", "hiro_pheromone"):
        run = _loaded(env, algo, with_overrides(agent(algo)[0], TINY_HIRO))
        assert [f.name for f in sw.families(run, sw.SweepConfig(episodes=2))] == ["noise", "fgsm_worker"]


class CountSteps(Wrapper):
    """Counts how often `step` is traced (a Python side effect runs at trace time only)."""

    traces = 0

    def step(self, state, action):
        CountSteps.traces += 1
        return self.env.step(state, action)


def test_a_scale_and_start_range_sweep_traces_the_step_once():
    env = CountSteps(hrljax.make("point_maze"))
    config = agent("td3")[0](num_envs=2, total_steps=64, chunk_steps=32, learning_starts=16, batch_size=4,
                             buffer_size=64, actor_hidden=(4,), critic_hidden=(4,))
    run = _loaded(env, "td3", config)
    [family] = sw.families(run, sw.SweepConfig(episodes=2, families=("env",)))
    assert len(family.rows) == len(sw.SCALES) + len(sw.START_RANGES) == 16
    CountSteps.traces = 0
    res = sw.run_family(family, run.state, jax.random.PRNGKey(0))
    assert CountSteps.traces == 1
    assert res.returns.shape == (1, 16, 2)
    # the default point (s = 4, d = 0.1) is the clean evaluation
    clean = jax.tree.map(lambda x: x[None], evaluate(env, run.trainer.act, jax.tree.map(lambda x: x[0], run.state),
                                                     jax.random.PRNGKey(0), 2))
    _assert_clean(res, sw.SCALES.index(4.0), clean, "s = 4")


def test_blocks_of_points_reuse_one_program_and_give_the_unblocked_results():
    """`block`: 7 points 3 at a time (the last block padded) through one trace of the step."""
    run = _trained_probe()
    env = CountSteps(run.env)
    run = run._replace(env=env, trainer=agent("ddpg")[1](run.config, env))
    state = without_buffers(run.state, batch_dims=1)
    [family] = sw.families(run, sw.SweepConfig(epsilons=(0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5), episodes=8,
                                               families=("noise",)))
    key = jax.random.PRNGKey(0)
    whole = sw.run_family(family, state, key)
    CountSteps.traces = 0
    program = sw.compile_family(family)
    blocked = sw.run_family(family, state, key, block=3, program=program)
    assert CountSteps.traces == 1
    assert blocked.returns.shape == whole.returns.shape == (2, 7, 8)
    for x, y in zip(jax.tree.leaves(blocked), jax.tree.leaves(whole)):
        np.testing.assert_array_equal(x, y)


def test_sweep_is_deterministic_for_a_seed():
    run = _trained_probe()
    config = sw.SweepConfig(epsilons=(0.1,), episodes=32, families=("noise",))
    assert sw.sweep(run, config) == sw.sweep(run, config)
    other = sw.sweep(run, sw.SweepConfig(epsilons=(0.1,), episodes=32, families=("noise",), seed=1))
    assert other != sw.sweep(run, config)


def test_make_sweep_cli_reads_runs_and_writes_rows_and_figures(tmp_path, capsys):
    tiny = ["--num-envs", "4", "--total-steps", "400", "--chunk-steps", "200", "--learning-starts", "100",
            "--batch-size", "16", "--buffer-size", "256", "--actor-hidden", "8", "--critic-hidden", "8",
            "--eval-every", "0", "--no-progress", "--runs-dir", str(tmp_path), "--num-seeds", "2"]
    train(*parse(["--env", "probe_obs_action", "--algo", "td3", *tiny]))
    run_dir = train(*parse(["--env", "probe_obs_action", "--algo", "ddpg", *tiny]))
    assert [d.parent.name for d in find_runs(tmp_path, "probe_obs_action")] == ["ddpg", "td3"]
    loaded = load_run(run_dir)
    assert loaded.instances == 2 and loaded.algo == "ddpg"

    out = tmp_path / "sweep" / "rows.json"
    code = sw.main(["--env", "probe_obs_action", "--runs-dir", str(tmp_path), "--episodes", "4",
                    "--out", str(out), "--devices", "0"])
    assert code == 0
    saved = json.loads(out.read_text())
    rows = saved["rows"]
    eps = len(sw.EPSILONS)
    assert len(rows) == 2 * 2 * (eps + 2 * eps)  # agents × instances × (noise + FGSM ±targeted)
    assert {r["agent"] for r in rows} == {"ddpg", "td3"}
    assert set(rows[0]) == {"env", "agent", "instance", "attack", "level", "type", "param", "value",
                            "mean_return", "success_rate", "episodes"}
    for name in ("noise.png", "fgsm_untargeted.png", "fgsm_targeted.png"):
        assert (out.parent / name).stat().st_size > 0

    # the CLI's default splits each point's episodes over the cores: a child process with two host
    # devices (restored states used to be committed to one device, and every program refused them)
    split = tmp_path / "split" / "rows.json"
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    done = subprocess.run([sys.executable, "-m", "hrljax.eval.sweep", "--env", "probe_obs_action", "--runs-dir",
                           str(tmp_path), "--episodes", "4", "--families", "noise", "--out", str(split),
                           "--devices", "2"], env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    split_rows = json.loads(split.read_text())["rows"]
    same = [r for r in rows if r["attack"] == "noise"]
    assert [(r["agent"], r["instance"], r["value"]) for r in split_rows] == [(r["agent"], r["instance"], r["value"])
                                                                             for r in same]
    np.testing.assert_allclose([r["mean_return"] for r in split_rows], [r["mean_return"] for r in same], atol=1e-4)

    assert sw.main(["--env", "probe_obs_action", "--runs-dir", str(tmp_path), "--agents", "hiro", "--devices", "0"]) == 2
    assert "no trained run of hiro" in capsys.readouterr().err
    with pytest.raises(ValueError, match="families"):
        sw.SweepConfig(families=("bogus",))


def test_observe_hook_feeds_each_level_its_own_view():
    """Through make_evaluate's hook, the manager decides on the first view and the worker acts
    on the second (the plumbing dependency types 3 and 4 rely on)."""
    env = hrljax.make("probe_goal")
    manager = Manager(init=lambda k: (), propose=None, act=lambda ms, obs, key: obs[:, :2], learn=no_learning)
    worker = Worker(init=lambda k: (), explore=None, act=lambda ws, obs, goal: jnp.tanh(obs[:, 2:] + goal),
                    learn=None, next_goal=lambda obs, goal, nxt: goal, env_action=lambda a: a)
    stack = VmapWrapper(TimeLimit(env), 3)
    hs = HierarchyState(manager=(), worker=(), env_state=stack.reset(jax.random.PRNGKey(0)),
                        goal=jnp.zeros((3, 2)), episodes=EpisodeStats.create(3), key=jax.random.PRNGKey(1),
                        steps=jnp.zeros((), jnp.int32))

    def observe(hs, obs, goal):
        return obs + 10.0, obs - 10.0   # the manager's view, the worker's view

    segment = make_segment(manager, worker, stack, 4, learn=False, observe=observe, fresh_goals=False)
    _, (_, seg) = jax.jit(segment)(hs)
    true_first = np.asarray(seg.worker_obs[:, 0])
    np.testing.assert_allclose(seg.goal, true_first[:, :2] + 10.0, rtol=1e-6)
    expected = np.tanh(np.asarray(seg.worker_obs[:, :, 2:]) - 10.0 + np.asarray(seg.goal)[:, None])
    np.testing.assert_allclose(seg.worker_action, expected, rtol=1e-5, atol=1e-6)
