"""``experiments.orchard_avoid_worker``: the workers folder of part 2 links the pipeline's W1–W3
and the lane-trained W4 (a stale link is replaced), and the table counts the paired draws (no env
is stepped)."""

from __future__ import annotations

import hrljax  # noqa: F401  (first: its XLA flags)
from experiments.orchard_avoid_worker import COLUMNS, MANAGER_COLUMNS, STARTS, lane_workers, markdown


def test_the_lane_workers_folder_links_w1_to_w3_from_the_pipeline_and_w4_from_its_lane_run(tmp_path):
    runs = tmp_path / "runs"
    for env in ("orchard_arm_reach", "orchard_arm_avoid", "orchard_base_reach", "orchard_base_avoid"):
        (runs / env / "ddpg" / "20260101-000000").mkdir(parents=True)
    lane_run = tmp_path / "w4_lane" / "orchard_base_avoid" / "ddpg" / "20260102-000000"
    lane_run.mkdir(parents=True)
    scratch = tmp_path / "scratch"
    (scratch / "lane_workers").mkdir(parents=True)
    (scratch / "lane_workers" / "orchard_base_avoid").symlink_to(runs / "orchard_base_avoid")  # stale
    folder = lane_workers(scratch, runs, lane_run)
    links = {p.name: p.resolve() for p in folder.iterdir()}
    assert links == {"orchard_arm_reach": (runs / "orchard_arm_reach").resolve(),
                     "orchard_arm_avoid": (runs / "orchard_arm_avoid").resolve(),
                     "orchard_base_reach": (runs / "orchard_base_reach").resolve(),
                     "orchard_base_avoid": lane_run.parents[1].resolve()}
    assert lane_workers(scratch, runs, lane_run) == folder  # a second call keeps the links


def test_the_table_counts_the_draws_in_which_the_lane_w4s_manager_collided_less():
    cell = lambda v: {"mean": v, "se": 0.0}  # noqa: E731
    alone = {"end": {s: {c: cell(0.1) for c in COLUMNS} for s in STARTS}}
    rows = lambda coll: [{"key": k, **{c: {"mean": (v if c == "collisions" else 1.0), "std": 0.0}  # noqa: E731
                                       for c in MANAGER_COLUMNS}} for k, v in enumerate(coll)]
    result = {"alone": alone, "meta": {"episodes": 4, "seeds": 2, "manager_episodes": 3, "draws": 3},
              "managers": {"rows": {"hddpg (end W4)": rows([1.0, 1.0, 2.0]), "hddpg (lane W4)": rows([0.5, 1.5, 1.0])},
                           "train_s": {"hddpg (end W4)": 1.0, "hddpg (lane W4)": 2.0}}}
    md = markdown(result)
    assert "on 2 of 3 paired draws" in md
    assert "| hddpg (lane W4) | 1.00 | 1.00 | 1.00 | 1.00 | 0.50–1.50 | 2 |" in md
    assert "| end | 0.100 ± 0.000" in md
