"""The training CLI and host loop: config parity with `make train`, bad values, run records,
SIGTERM, SIGKILL + resume bit-for-bit, key reuse."""

from __future__ import annotations

import json
import os
import pathlib
import shlex
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pytest

import hrljax
from hrljax.agents.ddpg import DDPGConfig, make_train
from hrljax.agents.registry import algorithms
from hrljax.agents.td3 import TD3Config
from hrljax.io.checkpoint import Checkpointer
from hrljax.runner import RunConfig, train
from hrljax.train import main, parse

ROOT = pathlib.Path(__file__).resolve().parents[1]
SMALL = ["--env", "probe_two_step", "--algo", "td3", "--num-envs", "2", "--total-steps", "600",
         "--chunk-steps", "100", "--learning-starts", "50", "--batch-size", "8", "--buffer-size", "128",
         "--actor-hidden", "8", "--critic-hidden", "8", "--eval-every", "2", "--eval-episodes", "2",
         "--checkpoint-every", "1", "--no-progress"]


def test_cli_and_make_build_the_same_config():
    cli = parse(["--env", "point_maze", "--algo", "td3", "--seed", "3", "--actor-lr", "3e-4"])
    cmd = subprocess.run(["make", "-s", "-n", "train", "ENV=point_maze", "ALGO=td3",
                          "ARGS=--seed 3 --actor-lr 3e-4"], cwd=ROOT, capture_output=True, text=True,
                         check=True).stdout.strip()
    argv = shlex.split(cmd)
    assert argv[1:3] == ["-m", "hrljax.train"]
    assert parse(argv[3:]) == cli
    assert cli == (RunConfig(env="point_maze", algo="td3", seed=3), TD3Config(actor_lr=3e-4))


@pytest.mark.parametrize("argv, pattern", [
    (["--algo", "sac"], "unknown algo 'sac'; expected one of: " + ", ".join(algorithms())),
    (["--algo", "ddpg", "--env", "mountain_car"], "need continuous actions; env 'mountain_car'"),
    (["--algo", "ddpg", "--actor-lr", "-1"], "DDPGConfig.actor_lr=-1.0: must be a finite number > 0"),
    (["--env", "point_mase"], "env='point_mase': expected one of"),
])
def test_bad_values_exit_2_naming_field_and_value(argv, pattern, capsys, tmp_path):
    try:
        code = main([*argv, "--runs-dir", str(tmp_path), "--total-steps", "100", "--chunk-steps", "100"])
    except SystemExit as exit_:  # tyro reports parse-time errors itself
        code = exit_.code
    assert code == 2
    err = " ".join(capsys.readouterr().err.split()).replace("│", "")
    assert " ".join(pattern.split()) in " ".join(err.split())


def _final_arrays(run_dir: pathlib.Path, like):
    ckpt = Checkpointer(run_dir / "checkpoints")
    step, state = ckpt.restore(like)
    ckpt.close()
    return step, state


def test_run_directory_records(tmp_path):
    run, agent = parse([*SMALL, "--runs-dir", str(tmp_path)])
    run_dir = train(run, agent)
    assert run_dir.parent == tmp_path / "probe_two_step" / "td3"
    config = json.loads((run_dir / "config.json").read_text())
    assert config["agent"]["actor_lr"] == agent.actor_lr and config["run"]["env"] == "probe_two_step"
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    assert [r["steps"] for r in rows] == [100, 200, 300, 400, 500, 600]
    for key in ("env_steps_per_s", "updates_per_s", "critic_loss", "episode_return", "episode_length"):
        assert key in rows[-1]
    assert "eval_return" in rows[1] and "eval_return" not in rows[0]
    assert list((run_dir / "tb").glob("events.out.tfevents.*"))


def test_a_monitor_adds_to_the_rows_and_ends_the_run_checkpointed(tmp_path):
    run, agent = parse([*SMALL, "--num-seeds", "2", "--eval-every", "0", "--checkpoint-every", "10",
                        "--runs-dir", str(tmp_path)])
    seen = []

    def monitor(state, row):
        assert jax.tree.leaves(state)[0].shape[0] == 2  # the vmapped state, one instance per seed
        seen.append(row["steps"])
        row["per_seed"]["twice"] = [2 * x for x in row["per_seed"]["critic_loss"]]
        return len(seen) == 3

    run_dir = train(run, agent, monitor=monitor)
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    assert [r["steps"] for r in rows] == [100, 200, 300] == seen
    for r in rows:
        per_seed = r["per_seed"]
        assert len(per_seed["critic_loss"]) == 2 and per_seed["twice"] == [2 * x for x in per_seed["critic_loss"]]
        np.testing.assert_allclose(np.mean(per_seed["critic_loss"]), r["critic_loss"], rtol=1e-6)
    ckpt = Checkpointer(run_dir / "checkpoints")
    assert ckpt.steps() == [3]  # not a checkpoint chunk (every 10): saved because the monitor ended the run
    ckpt.close()


def _spawn(args, tmp_path):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen([sys.executable, "-m", "hrljax.train", *args, "--runs-dir", str(tmp_path)],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _wait_for_checkpoint(tmp_path, step, proc, timeout=300):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        found = list(tmp_path.glob(f"probe_two_step/td3/*/checkpoints/{step}"))
        if found:
            return found[0].parents[1]
        if proc.poll() is not None:
            pytest.fail(f"training exited early:\n{proc.stdout.read()}")
        time.sleep(0.05)
    proc.kill()
    pytest.fail("no checkpoint appeared")


def test_sigkill_then_resume_equals_uninterrupted_run(tmp_path):
    long = [a if a != "600" else "3000" for a in SMALL]
    proc = _spawn(long, tmp_path / "killed")
    run_dir = _wait_for_checkpoint(tmp_path / "killed", 2, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    run, agent = parse([*long, "--runs-dir", str(tmp_path / "killed"), "--resume", str(run_dir)])
    train(run, agent)
    straight = train(*parse([*long, "--runs-dir", str(tmp_path / "straight")]))
    like = jax.vmap(make_train(agent, hrljax.make("probe_two_step")).init)(jax.random.split(jax.random.PRNGKey(0), 1))
    (s1, a), (s2, b) = _final_arrays(run_dir, like), _final_arrays(straight, like)
    assert s1 == s2 == 30
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_sigterm_saves_and_exits_zero(tmp_path):
    long = [a if a != "600" else "100000" for a in SMALL]
    proc = _spawn(long, tmp_path)
    run_dir = _wait_for_checkpoint(tmp_path, 1, proc)
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 0, out
    assert "SIGTERM: saved chunk" in out
    steps = sorted(int(p.name) for p in (run_dir / "checkpoints").iterdir() if p.name.isdigit())
    assert steps and steps[-1] < 1000


def test_resume_without_readable_checkpoint_exits_nonzero(tmp_path, capsys):
    empty = tmp_path / "probe_two_step" / "td3" / "run"
    (empty / "checkpoints").mkdir(parents=True)
    code = main([*SMALL, "--runs-dir", str(tmp_path), "--resume", str(empty)])
    assert code == 1 and "no checkpoint in" in capsys.readouterr().err


def test_no_random_key_is_reused():
    config = DDPGConfig(num_envs=2, total_steps=200, chunk_steps=100, learning_starts=50, batch_size=8,
                        buffer_size=64, actor_hidden=(8,), critic_hidden=(8,))
    trainer = make_train(config, hrljax.make("probe_constant"))
    with jax.debug_key_reuse(True):
        trainer.train(jax.random.key(0))
