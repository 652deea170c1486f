"""The orchard's reward terms reach a training run's `metrics.jsonl`: summed per episode
(`Env.episode_metrics`) in the chunk metrics of the trainer, as `episode_reward/<term>`.

The run steps the orchard on the C backend (`--physics c`): the terms are the same JAX code on
either backend, and the C backend's program compiles in half the time."""

from __future__ import annotations

import json
import math

import hrljax
from hrljax.train import main

TINY = ["--env", "orchard", "--algo", "ddpg", "--env-overrides", "episode_length=10", "--num-envs", "2",
        "--total-steps", "40", "--chunk-steps", "20", "--learning-starts", "20", "--batch-size", "8",
        "--buffer-size", "64", "--actor-hidden", "8", "--critic-hidden", "8", "--eval-every", "0",
        "--no-progress", "--physics", "c"]


def test_a_tiny_orchard_run_logs_every_reward_term_per_episode(tmp_path):
    assert main([*TINY, "--runs-dir", str(tmp_path)]) == 0
    (path,) = tmp_path.glob("orchard/ddpg/*/metrics.jsonl")
    rows = [json.loads(line) for line in path.read_text().splitlines()]
    assert len(rows) == 2
    terms = hrljax.make("orchard").reward_scales()
    assert set(terms) == {"apple", "arrival", "touch", "progress", "avoid"}
    for row in rows:
        assert row["episodes"] == 2  # a 20-step chunk of two envs: one 10-step episode each
        for k in terms:
            assert math.isfinite(row[f"episode_reward/{k}"]), (k, row)
        assert row["episode_reward/avoid"] <= 0 and row["episode_reward/touch"] <= 0
        total = sum(row[f"episode_reward/{k}"] for k in terms)
        assert math.isclose(total, row["episode_return"], rel_tol=1e-4, abs_tol=1e-4)
