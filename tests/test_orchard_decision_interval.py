"""``experiments.orchard_decision_interval``: the pipeline's HDDPG stage, one decision every c steps."""

from __future__ import annotations

import dataclasses

import hrljax  # noqa: F401  (first: its XLA flags)
from experiments.orchard_decision_interval import interval_config
from hrljax.pipelines import orchard


def test_an_interval_changes_only_the_decision_step_its_discount_and_updates():
    stage = next(cfg for _, algo, _, cfg in orchard.stages(orchard.PipelineConfig(runs_dir="/w")) if algo == "hddpg")
    assert stage.segment_steps == 1
    five = interval_config("/w", 5, stage.total_steps)
    assert (five.segment_steps, five.gamma, five.updates_per_segment) == (5, 0.951, 5 * stage.updates_per_segment)
    assert dataclasses.replace(five, segment_steps=1, gamma=stage.gamma,
                               updates_per_segment=stage.updates_per_segment) == stage
    assert five.chunk_steps % (five.num_envs * 5) == 0
    assert interval_config("/w", 1, stage.total_steps) == stage
