"""Pipeline stages (hrljax.pipelines.stages): skip a finished stage, and stop the whole pipeline
on SIGTERM instead of running every later stage for one chunk."""

from __future__ import annotations

import pytest

import hrljax.train
from hrljax.agents.ddpg import DDPGConfig
from hrljax.pipelines.stages import run_stage

TINY = DDPGConfig(num_envs=2, total_steps=64, chunk_steps=32, learning_starts=16, batch_size=8,
                  actor_hidden=(8,), critic_hidden=(8,), buffer_size=128)


def test_a_finished_stage_is_skipped(tmp_path):
    first = run_stage(str(tmp_path), "probe_obs_action", "ddpg", 1, TINY, progress=False, log=lambda m: None)
    lines = []
    again = run_stage(str(tmp_path), "probe_obs_action", "ddpg", 1, TINY, progress=False, log=lines.append)
    assert again == first and "skipping" in lines[0]


def test_a_stage_with_other_settings_is_trained_afresh(tmp_path):
    """Another agent config (here observation normalisation) is not the finished run's stage; a
    field the saved run predates counts as its default."""
    import dataclasses
    import json

    first = run_stage(str(tmp_path), "probe_obs_action", "ddpg", 1, TINY, progress=False, log=lambda m: None)
    other = run_stage(str(tmp_path), "probe_obs_action", "ddpg", 1, dataclasses.replace(TINY, normalise_obs=True),
                      progress=False, log=lambda m: None)
    assert other != first
    saved = json.loads((other / "config.json").read_text())
    del saved["agent"]["normalise_obs"]  # as written before the field existed: it means False
    (other / "config.json").write_text(json.dumps(saved))
    lines = []
    assert run_stage(str(tmp_path), "probe_obs_action", "ddpg", 1, TINY, progress=False, log=lines.append) == other
    assert "skipping" in lines[0]


def test_sigterm_during_a_stage_stops_the_pipeline(tmp_path, monkeypatch):
    monkeypatch.setattr(hrljax.train._Stop, "requested", True)  # as if SIGTERM arrived mid-stage
    lines = []
    with pytest.raises(SystemExit) as stop:
        run_stage(str(tmp_path), "probe_obs_action", "ddpg", 1, TINY, progress=False, log=lines.append)
    assert stop.value.code == 0 and "run the same command again to resume" in lines[-1]
    assert list((tmp_path / "probe_obs_action" / "ddpg").glob("*/checkpoints/1"))


def test_a_stage_is_reused_by_its_resolved_env_config(tmp_path):
    """An override naming a default resolves to the finished run's env config, so it is reused; a
    run saved under another registered default (here ``reward_scale`` 2) is trained afresh."""
    import json

    first = run_stage(str(tmp_path), "probe_obs_action", "ddpg", 1, TINY, progress=False, log=lambda m: None)
    saved = json.loads((first / "config.json").read_text())
    assert saved["env"]["reward_scale"] == 1.0
    lines = []
    same = run_stage(str(tmp_path), "probe_obs_action", "ddpg", 1, TINY, progress=False, log=lines.append,
                     env_overrides=("reward_scale=1.0",))
    assert same == first and "skipping" in lines[0]
    saved["env"]["reward_scale"] = 2.0  # as if the registry's default had been 2 when it trained
    (first / "config.json").write_text(json.dumps(saved))
    assert run_stage(str(tmp_path), "probe_obs_action", "ddpg", 1, TINY, progress=False,
                     log=lambda m: None) != first
