"""Hierarchies through the same CLI, run directory and checkpoints as the flat agents."""

from __future__ import annotations

import json

import jax
import numpy as np
import pytest

import hrljax
from hrljax.agents.registry import agent
from hrljax.io.checkpoint import Checkpointer
from hrljax.io.logging import jsonable
from hrljax.runner import train
from hrljax.train import parse

TINY = ["--num-envs", "4", "--segment-steps", "5", "--total-steps", "800", "--chunk-steps", "400",
        "--worker.learning-starts", "200", "--worker.batch-size", "16", "--worker.buffer-size", "512",
        "--worker.actor-hidden", "8", "--worker.critic-hidden", "8", "--eval-every", "1", "--eval-episodes", "2",
        "--checkpoint-every", "1", "--no-progress"]
MANAGER = {"hiro": ["--manager.learning-starts", "200", "--manager.batch-size", "16", "--manager.buffer-size", "512",
                    "--manager.actor-hidden", "8", "--manager.critic-hidden", "8"],
           "hiro_dqn": ["--manager.learning-starts", "200", "--manager.batch-size", "16", "--manager.buffer-size",
                        "512", "--manager.hidden", "8"]}
MANAGER["hiro_frozen"] = MANAGER["hiro"]
"""The flags of each learned manager's own config, at `TINY`'s sizes."""


@pytest.mark.parametrize("algo", ["hiro", "hiro_dqn", "hiro_frozen", "hiro_random", "hiro_pheromone", "hiro_blend"])
def test_every_hierarchy_trains_through_the_cli(algo, tmp_path):
    _, agent_config = parse(["--algo", algo, *TINY, *MANAGER.get(algo, [])])
    run_dir = train(*parse(["--env", "probe_goal", "--algo", algo, *TINY, *MANAGER.get(algo, []),
                            "--runs-dir", str(tmp_path)]))
    assert run_dir.parent == tmp_path / "probe_goal" / algo
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    assert [r["steps"] for r in rows] == [400, 800]
    assert np.isfinite(rows[-1]["eval_return"]) and np.isfinite(rows[-1]["episode_return"])
    config = json.loads((run_dir / "config.json").read_text())
    assert config["agent"]["manager"] == jsonable(agent_config.manager)
    assert config["agent"]["worker"]["batch_size"] == 16
    # what `make video` and per-step metrics act with: the first seed's greedy hierarchy, goal carried
    from hrljax.agents.common.acting import WithMemory
    from hrljax.agents.runs import load_run
    from hrljax.eval.episodes import episode_metrics
    from hrljax.video import policy_of

    loaded = load_run(run_dir)
    assert loaded.config == agent_config  # the nested levels come back as their config types
    if algo == "hiro":  # the same run saved in the flat form that predates the levels' configs
        flat = dict(manager="td3", num_envs=4, segment_steps=5, total_steps=800, chunk_steps=400,
                    learning_starts=200, batch_size=16, buffer_size=512, actor_hidden=[8], critic_hidden=[8])
        (run_dir / "config.json").write_text(json.dumps({**config, "agent": flat}))
        assert load_run(run_dir).config == agent_config
    policy = policy_of(loaded)
    assert isinstance(policy, WithMemory)
    out = jax.jit(lambda k: episode_metrics(loaded.env, policy, k, 2))(jax.random.PRNGKey(0))
    assert np.all(np.asarray(out["length"]) == loaded.env.episode_length) and np.all(np.isfinite(out["return"]))


@pytest.mark.slow
def test_make_train_point_push_hiro_runs(tmp_path):
    # `make train ENV=point_push ALGO=hiro`, on a tiny budget: the MJX env through the same path.
    # Without evaluation (tested through the CLI on probe_goal above): compiling the hierarchy's
    # evaluation of 500-step MJX episodes cost 31 of this test's 78 s.
    no_eval = list(TINY) + MANAGER["hiro"]
    no_eval[TINY.index("--eval-every") + 1] = "0"
    run_dir = train(*parse(["--env", "point_push", "--algo", "hiro", *no_eval, "--runs-dir", str(tmp_path)]))
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    assert [r["steps"] for r in rows] == [400, 800]
    for name in ("worker_critic_loss", "worker_intrinsic_reward", "manager_critic_loss", "manager_q"):
        assert np.isfinite(rows[-1][name]), (name, rows[-1])
    assert list((run_dir / "tb").glob("events.out.tfevents.*"))


@pytest.mark.slow
def test_hierarchy_checkpoint_holds_every_level_and_resumes_exactly(tmp_path):
    args = ["--env", "probe_goal", "--algo", "hiro", *TINY, *MANAGER["hiro"]]
    straight = train(*parse([*args, "--runs-dir", str(tmp_path / "a")]))
    half = [a if a != "800" else "400" for a in args]
    first = train(*parse([*half, "--runs-dir", str(tmp_path / "b")]))
    # continue the 400-step run to 800 steps from its checkpoint
    resumed = train(*parse([*args, "--runs-dir", str(tmp_path / "b"), "--resume", str(first)]))
    assert resumed == first
    run_cfg, agent_cfg = parse(args)
    like = jax.vmap(agent(run_cfg.algo)[1](agent_cfg, hrljax.make("probe_goal")).init)(
        jax.random.split(jax.random.PRNGKey(0), 1))
    states = []
    for d in (straight, resumed):
        ckpt = Checkpointer(d / "checkpoints")
        step, state = ckpt.restore(like)
        ckpt.close()
        assert step == 2
        states.append(state)
    a, b = states
    # every level is in the checkpoint: manager and worker learners and both replay buffers
    assert int(a.manager.buffer.size[0]) > 0 and int(a.worker.buffer.size[0]) > 0
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    # an older checkpoint by its chunk (what experiments/orchard_eval_spread evaluates): the same
    # in both runs, not the newest, and a chunk that was never saved is named with those that were
    from hrljax.agents.runs import load_run
    from hrljax.io.checkpoint import NoReadableCheckpoint

    old = [jax.tree.leaves(load_run(d, step=1).state) for d in (straight, resumed)]
    for x, y in zip(*old):
        np.testing.assert_array_equal(x, y)
    assert any(not np.array_equal(x, np.asarray(y)) for x, y in zip(old[0], jax.tree.leaves(a)))
    with pytest.raises(NoReadableCheckpoint, match=r"no checkpoint 3 in .*\(saved: \[1, 2\]\)"):
        load_run(straight, step=3)
