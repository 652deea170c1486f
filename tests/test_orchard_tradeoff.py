"""``experiments.orchard_tradeoff``: ``human_rule`` — W4 overrides the harvest rule exactly while the
nearest human closes in within the clearance (hand-built observations, no env); ``table_rows`` —
which pipeline-table rows the figure and table draw."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

import hrljax  # noqa: F401  (first: its XLA flags)
from experiments.orchard_tradeoff import PLACEHOLDER_STEPS, human_rule, table_rows
from hrljax.envs.orchard import OBS_BLOCKS, WORKER_ORDER
from hrljax.envs.orchard import build_xml as X
from hrljax.envs.orchard.orchard import HUMAN_SPEED_NORM, OBS_SIZE, SENSE_BASE


def _obs(ahead_m: float, closing_mps: float) -> jnp.ndarray:
    """Nothing near the platform or the arm, not arrived; the nearest human ``ahead_m`` in front of
    the platform's centre, its relative velocity ``closing_mps`` towards the platform."""
    obs = np.zeros(OBS_SIZE + 4, np.float32)
    obs[OBS_BLOCKS["base_avoid"][0]] = 1.0              # nearest obstacle at the sensing range
    a0 = OBS_BLOCKS["arm_avoid"][0]
    obs[a0:a0 + 6] = 1.0                                 # every link clear
    obs[OBS_SIZE] = ahead_m / SENSE_BASE
    obs[OBS_SIZE + 2] = -closing_mps / HUMAN_SPEED_NORM
    return jnp.asarray(obs)


def test_the_human_rule_switches_to_base_avoid_only_for_a_human_closing_within_the_clearance():
    k = WORKER_ORDER.index
    gap = 0.8 - X.BASE_RADIUS - X.HUMAN_RADIUS           # 0.23 m between them
    assert int(human_rule(_obs(0.8, 0.5), human_clearance=0.6)) == k("base_avoid")
    assert int(human_rule(_obs(0.8, 0.5), human_clearance=gap - 0.01)) == k("base_reach")  # not yet
    assert int(human_rule(_obs(0.8, -0.5), human_clearance=0.6)) == k("base_reach")        # walking away
    batch = jnp.stack([_obs(0.8, 0.5), _obs(1.9, 0.5)])
    np.testing.assert_array_equal(np.asarray(human_rule(batch, human_clearance=1.0)),
                                  [k("base_avoid"), k("base_reach")])


def test_table_rows_skip_the_rule_repeated_random_and_placeholder_flat_baselines():
    row = {"apples": {"mean": 1.0, "std": 0.0}}
    agents = ("hddpg", "hppo", "ddpg", "ppo", "rule", "random")
    tables = {
        "orchard": {"meta": {"config": {"flat_steps": 120_000}}, "results": {a: row for a in agents}},
        "variant": {"meta": {"config": {"flat_steps": PLACEHOLDER_STEPS - 1}}, "results": {a: row for a in agents}},
    }
    drawn = [(name, table) for name, table, _ in table_rows(tables)]
    assert drawn == [("hddpg", "orchard"), ("hppo", "orchard"), ("ddpg", "orchard"), ("ppo", "orchard"),
                     ("random", "orchard"), ("hddpg", "variant"), ("hppo", "variant")]
