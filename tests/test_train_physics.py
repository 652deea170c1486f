"""Training on the C physics backend: `--physics c` reaches the env; a TD3 run and a HIRO run
under the seed vmap train, checkpoint and resume from a checkpoint to the same arrays and metrics
as a run that was never interrupted; `load_run` rebuilds the run on the backend it trained on."""

from __future__ import annotations

import json
import shutil

import jax
import numpy as np
import pytest

from hrljax.agents.runs import load_run
from hrljax.io.checkpoint import Checkpointer
from hrljax.runner import RunConfig, train
from hrljax.train import main, parse

TINY = ["--env", "point_maze", "--algo", "td3", "--physics", "c", "--num-seeds", "2", "--num-envs", "2",
        "--total-steps", "160", "--chunk-steps", "40", "--learning-starts", "20", "--batch-size", "8",
        "--buffer-size", "64", "--actor-hidden", "8", "--critic-hidden", "8", "--eval-every", "2",
        "--eval-episodes", "1", "--checkpoint-every", "1", "--max-checkpoints", "4", "--no-progress",
        "--env-overrides", "episode_length=30"]
HIRO = ["--env", "point_maze", "--algo", "hiro", "--physics", "c", "--num-seeds", "2", "--num-envs", "2",
        "--segment-steps", "5", "--total-steps", "160", "--chunk-steps", "40", "--worker.learning-starts", "20",
        "--worker.batch-size", "8", "--worker.buffer-size", "64", "--worker.actor-hidden", "8",
        "--worker.critic-hidden", "8", "--manager.learning-starts", "20", "--manager.batch-size", "8",
        "--manager.buffer-size", "64", "--manager.actor-hidden", "8", "--manager.critic-hidden", "8",
        "--eval-every", "2", "--eval-episodes", "1", "--checkpoint-every", "1", "--max-checkpoints", "4",
        "--no-progress", "--env-overrides", "episode_length=30"]
FLAGS = {"td3": TINY, "hiro": HIRO}
"""Tiny runs of a flat agent and of a hierarchy on the C backend, under the seed vmap."""
TIMING = ("env_steps_per_s", "updates_per_s")


def _rows(run_dir):
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    return {r["steps"]: {k: v for k, v in r.items() if k not in TIMING} for r in rows}


def test_physics_flag_and_its_errors(tmp_path, capsys):
    run, _ = parse(TINY)
    env = run.make_env()
    assert run.physics == "c" and env.unwrapped.physics == "c" and run.env_config().physics == "c"
    assert parse(TINY[:4] + ["--physics", "mjx"])[0].make_env().unwrapped.physics == "mjx"
    with pytest.raises(ValueError, match="physics='c' and env override physics='mjx' disagree"):
        RunConfig(env="point_maze", physics="c", env_overrides=("physics=mjx",))
    try:  # not an MJCF env: the override is unknown there
        code = main(["--env", "probe_two_step", "--physics", "c", "--runs-dir", str(tmp_path)])
    except SystemExit as exit_:  # tyro reports parse-time errors itself
        code = exit_.code
    assert code == 2 and "unknown override(s) physics for env 'probe_two_step'" in capsys.readouterr().err


@pytest.mark.parametrize("algo", sorted(FLAGS))
def test_training_on_c_checkpoints_and_resumes_to_the_same_run(algo, tmp_path):
    flags = FLAGS[algo]
    run, agent = parse([*flags, "--runs-dir", str(tmp_path / "straight")])
    straight = train(run, agent)
    # the same run stopped after chunk 2: its later checkpoints removed, then resumed
    resumed = tmp_path / "resumed"
    shutil.copytree(straight, resumed)
    for step in (3, 4):
        shutil.rmtree(resumed / "checkpoints" / str(step))
    train(*parse([*flags, "--runs-dir", str(tmp_path / "resumed"), "--resume", str(resumed)]))

    a, b = _rows(straight), _rows(resumed)
    assert sorted(a) == sorted(b) == [40, 80, 120, 160]
    loss = "critic_loss" if algo == "td3" else "worker_critic_loss"
    assert a == b and np.isfinite(a[160]["eval_return"]) and a[160][loss] > 0
    loaded = load_run(straight)
    assert loaded.env.unwrapped.physics == "c" and loaded.step == 4
    ckpt = Checkpointer(resumed / "checkpoints")
    try:
        step, state = ckpt.restore(loaded.state)
    finally:
        ckpt.close()
    assert step == 4
    for x, y in zip(jax.tree.leaves(loaded.state), jax.tree.leaves(state)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
