"""``experiments/orchard_machines.py``: tables compared side by side (no training)."""

from __future__ import annotations

import json

import pytest

from experiments import orchard_machines as om


def _table(hddpg_collisions: float, wall_s: float) -> dict:
    rows = {agent: {c: {"mean": 1.0, "std": 0.0, "per_seed": [1.0]} for c in om.COLUMNS} for agent in om.AGENTS}
    rows["hddpg"]["collisions"]["mean"] = hddpg_collisions
    rows["random"]["collisions"]["mean"] = 2.0
    claims = [{"measure": m, "holds": m == "reward gain"} for m in ("reward gain", "travel distance", "execution time")]
    return {"meta": {"wall_s": wall_s, "claims": claims}, "results": rows}


def test_compare_gives_hddpgs_collisions_against_randoms_and_the_claims(tmp_path):
    result = om.compare({"a": _table(1.0, 600.0), "b": _table(3.0, 1200.0)})
    assert result["a"]["hddpg_collisions_vs_random"] == pytest.approx(-0.5)
    assert result["b"]["hddpg_collisions_vs_random"] == pytest.approx(0.5)
    assert result["a"]["claims"] == {"reward gain": True, "travel distance": False, "execution time": False}
    for label in "ab":
        (tmp_path / f"{label}.json").write_text(json.dumps(_table(1.0, 600.0)))
    out = tmp_path / "cmp"
    assert om.main(["--tables", f"a={tmp_path / 'a.json'}", f"b={tmp_path / 'b.json'}", "--out", str(out)]) == 0
    text = out.with_suffix(".md").read_text()
    assert "| a | 600 | -50 % | yes | no | no |" in text and "CPU not recorded" in text
    assert json.loads(out.with_suffix(".json").read_text())["tables"]["b"] == str(tmp_path / "b.json")


def test_a_table_argument_without_a_label_or_file_is_refused(tmp_path, capsys):
    with pytest.raises(SystemExit) as bad:
        om.main(["--tables", "nolabel", "--out", str(tmp_path / "x")])
    assert bad.value.code == 2 and "LABEL=PATH" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        om.main(["--tables", f"a={tmp_path / 'missing.json'}", "--out", str(tmp_path / "x")])
    assert "no file" in capsys.readouterr().err
