"""``experiments.orchard_eval_spread``: ``paired`` compares each kept checkpoint with the random
policy draw by draw (the same key: the same episodes), and ``spread`` spans every row (hand-built
rows, no env), and the markdown names what each run was trained with."""

from __future__ import annotations

import json

import pytest

import hrljax  # noqa: F401  (first: its XLA flags)
from experiments.orchard_eval_spread import COLUMNS, markdown, paired, spread, trained_with


def _row(chunk, key, collisions, **other):
    cells = {c: other.get(c, 0.0) for c in COLUMNS}
    cells["collisions"] = collisions
    return {"chunk": chunk, "key": key, **{c: {"mean": v, "std": 0.0, "per_seed": [v]} for c, v in cells.items()}}


def test_paired_differences_follow_the_key_and_count_the_draws_with_fewer_collisions():
    rows = {
        "hddpg": [_row(60, 7, 1.0, apples=5.0), _row(60, 1, 2.0, apples=4.0), _row(75, 7, 0.5), _row(75, 1, 1.5)],
        # random listed in the other key order: the pairing must go by key, not by position
        "random": [_row(None, 1, 1.0), _row(None, 7, 1.5)],
    }
    out = paired(rows)
    assert sorted(out) == ["hddpg@60", "hddpg@75"]
    at60 = out["hddpg@60"]
    assert at60["draws"] == 2 and at60["mean"]["collisions"] == pytest.approx(1.5)
    assert at60["mean"]["apples"] == pytest.approx(4.5) and at60["random_mean"]["collisions"] == pytest.approx(1.25)
    # key 7: 1.0 - 1.5; key 1: 2.0 - 1.0
    assert at60["minus_random"]["collisions"] == pytest.approx({"mean": 0.25, "min": -0.5, "max": 1.0})
    assert at60["draws_fewer_collisions_than_random"] == 1
    assert out["hddpg@75"]["draws_fewer_collisions_than_random"] == 1  # 0.5 < 1.5; 1.5 > 1.0
    s = spread(rows["hddpg"])
    assert s["collisions"] == pytest.approx({"min": 0.5, "max": 2.0, "mean": 1.25})


def test_the_markdown_names_what_each_run_was_trained_with(tmp_path):
    run = tmp_path / "hddpg"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({
        "run": {"env": "orchard", "algo": "hddpg", "env_overrides": ["touch_penalty=3", "observe_humans=true"]},
        "agent": {"total_steps": 600000},
        "code": [{"from_chunk": 0, "cpu": "CPU A"}, {"from_chunk": 40, "cpu": "CPU B"}, {"from_chunk": 60}]}))
    old = tmp_path / "old"
    old.mkdir()  # saved before runs recorded their CPU
    (old / "config.json").write_text(json.dumps({"run": {"env": "orchard"}, "agent": {"total_steps": 1000}}))
    assert trained_with(run) == {"env_overrides": ["touch_penalty=3", "observe_humans=true"],
                                 "total_steps": 600000, "cpu": ["CPU A", "CPU B"]}
    assert trained_with(old) == {"env_overrides": [], "total_steps": 1000, "cpu": []}
    rows = {"hddpg": [_row(60, 7, 1.0)], "random": [_row(None, 7, 1.5)]}
    text = markdown({"command": "cmd", "seeds": 1, "episodes": 2, "keys": [7], "rows": rows,
                     "spread": {a: spread(r) for a, r in rows.items()}, "paired": paired(rows),
                     "trained": {"hddpg": trained_with(run), "old": trained_with(old)}, "cpu": "CPU C"})
    assert "- hddpg: trained with env overrides touch_penalty=3 observe_humans=true, 600,000 env steps per seed, " \
           "on CPU A / CPU B" in text
    assert "- old: trained with env overrides none (the registered env), 1,000 env steps per seed, " \
           "on an unrecorded CPU" in text
    assert "- evaluated on CPU C" in text
