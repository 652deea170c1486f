"""The control pipeline: per-seed summaries of known responses, verdicts that follow the
intervals, and (slow) the whole pipeline at a tiny budget."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hrljax.pipelines import control, control_report

ROWS = ("PID hand", "PID ZN", "PID gradient", "DDPG direct", "DDPG Δu reward", "PID RL one-step",
        "PID RL online", "DDPG output adjustment")


def _ci(mean, half=0.5, n=5):
    return {"mean": mean, "low": mean - half, "high": mean + half, "n": n, "method": "test"}


def _intervals(iae: dict, tv: dict, rise: dict | None = None) -> dict:
    rise = rise or {}
    return {r: {"iae": _ci(iae[r]), "tv_u": _ci(tv[r]), "rise_time": _ci(rise.get(r, 1.0))} for r in ROWS}


def test_summarise_of_a_first_order_step_matches_its_closed_form():
    dt, tau, n, start = 0.01, 0.5, 600, 100
    t = dt * np.arange(n)
    y = np.where(t >= start * dt, 1.0 - np.exp(-(t - start * dt) / tau), 0.0)
    sp = np.where(np.arange(n) >= start, 1.0, 0.0)
    traces = {"y": np.stack([y, y])[None], "u": np.zeros((1, 2, n)), "setpoint": np.stack([sp, sp])[None],
              "start": np.full((1, 2), start, np.int32)}
    out = control.summarise(traces, dt)
    assert out["settled"] == [1.0]
    np.testing.assert_allclose(out["rise_time"], [tau * np.log(9)], rtol=2e-3)
    np.testing.assert_allclose(out["settling_time"], [tau * np.log(50)], rtol=2e-3)
    np.testing.assert_allclose(out["iae"], [np.sum(np.abs(sp - y)) * dt], rtol=1e-4)
    assert out["overshoot"] == [0.0] and out["tv_u"] == [0.0]


def test_verdicts_follow_the_intervals():
    iae = dict.fromkeys(ROWS, 10.0) | {"PID hand": 5.0, "PID ZN": 30.0, "PID gradient": 3.0}
    tv = dict.fromkeys(ROWS, 100.0) | {"PID hand": 30.0, "DDPG Δu reward": 40.0}
    verdicts = [c["verdict"] for c in control_report.check_claims(_intervals(iae, tv))]
    # E3 IAE higher than PID: refuted; TV higher: held; E4 TV lower: held; rise equal: held;
    # E5 all three at 10: similar; best by mean: the first of equals; gradient below both PIDs
    assert verdicts[:4] == ["refuted", "held", "held", "held"]
    assert verdicts[4] == "held (not separable)"
    assert verdicts[6] == "held"
    iae |= {"DDPG direct": 5.2, "PID RL one-step": 20.0, "PID gradient": 5.1}
    verdicts = [c["verdict"] for c in control_report.check_claims(_intervals(iae, tv))]
    assert verdicts[0] == "held"  # 5.2 ± 0.5 overlaps 5.0 ± 0.5: not separable
    assert verdicts[4] == "refuted (separable pairs)" and verdicts[5] == "refuted"
    assert verdicts[6] == "held against ZN only"


def test_e1_e2_verdicts_follow_the_intervals_and_need_their_rows():
    e1_big, e1_small, e2 = "E1 hidden (400, 300)", "E1 hidden (64, 32)", "E2 polyak 0.99, lr 10⁻²"
    rows = ROWS + (e1_big, e1_small, e2)
    iae = dict.fromkeys(rows, 10.0) | {e1_big: 10.4, e1_small: 12.0, e2: 8.5}
    ci = {r: {"iae": _ci(iae[r]), "tv_u": _ci(1.0), "rise_time": _ci(1.0)} for r in rows}
    claims = control_report.check_claims(ci)
    assert [c["verdict"] for c in claims[-3:]] == ["held (not separable)", "held", "refuted"]
    ci[e1_big]["iae"], ci[e2]["iae"] = _ci(8.0), _ci(10.3)
    assert [c["verdict"] for c in control_report.check_claims(ci)[-3:]] == ["refuted", "held", "not separable"]
    assert len(control_report.check_claims({r: ci[r] for r in ROWS})) == len(claims) - 3


def test_pipeline_config_names_the_field():
    with pytest.raises(ValueError, match="episodes"):
        control.PipelineConfig(episodes=0)
    with pytest.raises(ValueError, match="hidden"):
        control.PipelineConfig(experiments=("e1",), hidden=(32, 32))
    cfg = control.parse(["--experiments", "e1", "e2"])
    assert cfg.experiments == ("e1", "e2")
    assert control.ddpg_config(cfg, 800, **control.EXPERIMENTS["e2"][0][1]).tau == 0.01


@pytest.mark.slow
def test_the_pipeline_at_a_tiny_budget_writes_every_row(tmp_path):
    argv = ["--out", str(tmp_path), "--seeds", "2", "--episodes", "4", "--ddpg-steps", "800",
            "--tuning-steps", "320", "--grad-iterations", "3", "--num-envs", "4", "--experiments", "e2"]
    assert control.main(argv) == 0
    res = json.loads((tmp_path / "result.json").read_text())
    assert set(res["intervals"]) == set(ROWS) | {"E2 polyak 0.99, lr 10⁻²"}
    assert all(res["intervals"][r]["iae"]["n"] == 2 for r in res["intervals"])
    assert res["training"]["E2 polyak 0.99, lr 10⁻²"]["agent_overrides"]["tau"] == 0.01
    assert res["claims"][-1]["claim"].startswith("E2") and (tmp_path / "experiments.png").exists()
    assert res["provenance"]["command"].startswith("python -m hrljax.pipelines.control")
    assert (tmp_path / "responses.png").stat().st_size > 0 and (tmp_path / "training.png").exists()
    assert "| PID hand |" in (tmp_path / "result.md").read_text()
