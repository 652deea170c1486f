"""experiments/report.py: the bootstrap intervals the study pages quote, and the provenance every
kept experiments script writes."""

from __future__ import annotations

import json

import numpy as np

from experiments import report


def test_an_interval_holds_its_mean_narrows_with_agreement_and_drops_nans():
    wide = report.interval([0.0, 10.0, 2.0, 8.0, 5.0])
    assert wide["n"] == 5 and wide["mean"] == 5.0 and wide["low"] < 5.0 < wide["high"]
    tight = report.interval([5.0, 5.1, 4.9, 5.0, 5.0])
    assert tight["high"] - tight["low"] < (wide["high"] - wide["low"]) / 10
    assert report.interval([1.0, float("nan"), 3.0])["n"] == 2
    assert report.interval([])["n"] == 0 and report.cell(report.interval([])) == "–"
    assert report.interval([2.0, 2.0, 2.0])["low"] == report.interval([2.0, 2.0, 2.0])["high"] == 2.0


def test_with_provenance_names_the_command_commit_cpu_and_stack():
    out = report.with_provenance("experiments.mountain_car", {"runs": [1], "provenance": "old"})
    assert list(out) == ["provenance", "runs"] and out["runs"] == [1]
    p = out["provenance"]
    assert p["command"].startswith("python -m experiments.mountain_car")
    assert set(p["versions"]) >= {"jax", "jaxlib", "mujoco", "numpy"} and len(p["loadavg"]) == 3 and p["cpu"]


def test_the_report_writes_intervals_and_result_pages_from_the_jsons(tmp_path):
    row = {c: {"per_seed": list(np.arange(5.0) + k)} for k, c in enumerate(("apples", "return", "collisions",
                                                                           "human_collisions", "base_travel_m"))}
    (tmp_path / "orchard").mkdir()
    (tmp_path / "orchard" / "result.json").write_text(json.dumps({"results": {"hddpg": row}}))
    (tmp_path / "compile").mkdir()
    (tmp_path / "compile" / "result.json").write_text(json.dumps(
        {"provenance": {"command": "python -m experiments.compile_times", "commit": "abc", "cpu": "x"},
         "rows": [{"algo": "td3", "compile_s": 1.5}], "curve": list(range(100))}))
    assert report.main(["--root", str(tmp_path)]) == 0
    intervals = (tmp_path / "orchard" / "intervals.md").read_text()
    assert "| hddpg | 2.00 [" in intervals  # apples 0..4: mean 2
    page = (tmp_path / "compile" / "result.md").read_text()
    assert "`python -m experiments.compile_times` at commit `abc`" in page and "| `rows[0].compile_s` | 1.5 |" in page
    assert "curve" not in page
