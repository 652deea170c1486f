"""The navigation study's planner pipeline: the tour maps the house, pairs are connected, the result
records every row with provenance."""

import json

import jax
import numpy as np
import pytest

import hrljax
from hrljax.pipelines import navigation as N


def test_config_names_the_bad_field():
    with pytest.raises(ValueError, match="inflation"):
        N.NavigationConfig(inflation=0.4)
    with pytest.raises(ValueError, match="pairs"):
        N.NavigationConfig(pairs=0)


@pytest.mark.slow
def test_tour_maps_the_house_and_pairs_are_connected():
    cfg = N.NavigationConfig(pairs=8)
    env = hrljax.make("house_nav", observe_full=True)
    mapped = N.map_house(env, cfg)
    assert mapped["iou"] >= 0.99 and mapped["seen"] > 0.75 and mapped["tour_clearance_m"] >= 0.21
    pairs = N.draw_pairs(env, N.worlds(cfg)["furniture moved"], jax.random.PRNGKey(1), cfg)
    straight = np.linalg.norm(pairs["start"] - pairs["goal"], axis=-1)
    assert len(pairs["keys"]) == 8 and (pairs["shortest_m"] >= straight - 2 * cfg.resolution).all()


@pytest.mark.slow
def test_pipeline_writes_every_row(tmp_path):
    cfg = N.NavigationConfig(out=str(tmp_path), pairs=2, episode_length=40, timing_repeats=1)
    N.run(cfg)
    res = json.loads((tmp_path / "result.json").read_text())
    assert res["provenance"]["command"].startswith("python -m hrljax.pipelines.navigation")
    assert set(res["results"]) == {"static", "furniture moved", "people walking"}
    for rows in res["results"].values():
        assert set(rows) == set(N.PLANNERS)
        for row in rows.values():
            assert len(row["success"]) == 2 and set(row["success"]) <= {0.0, 1.0}
            assert all(c > 0 for c in row["compute_ms"])
    assert "| static | A* + DWA |" in (tmp_path / "result.md").read_text()
