"""The Panda pipeline's pieces (fast) and a tiny-budget run of the whole of it (slow)."""

from __future__ import annotations

import json

import pytest

import hrljax
from hrljax.envs.overrides import parse_overrides
from hrljax.pipelines import panda as pipeline
from hrljax.pipelines.stages import run_seconds
from hrljax.runner import RunConfig


def test_panda_reach_avoid_declares_the_two_sub_controllers():
    workers = hrljax.make("panda_reach_avoid").workers
    assert [(w.name, w.env) for w in workers] == [("reach", "panda_reach"), ("avoid", "panda_avoid")]
    assert workers[0].obs_index == tuple(range(17)) and workers[1].obs_index == tuple(range(20))
    assert hrljax.make("panda_avoid").config.p_o == 10.0 and hrljax.make("panda_reach").config.p_s == 4.0


def test_env_overrides_are_parsed_checked_and_named():
    assert parse_overrides(("p_o=1", "tau_o=0.05")) == {"p_o": 1, "tau_o": 0.05}
    run = RunConfig(env="panda_reach_avoid", algo="ddpg", env_overrides=("p_o=1", "p_s=10"))
    env = run.make_env()
    assert (env.config.p_o, env.config.p_s) == (1.0, 10.0)
    with pytest.raises(ValueError, match="p_x"):
        RunConfig(env="panda_reach_avoid", algo="ddpg", env_overrides=("p_x=1",))
    with pytest.raises(ValueError, match="KEY=VALUE"):
        parse_overrides(("p_o",))


def test_penalty_stages_go_to_their_own_runs_dirs():
    cfg = pipeline.PipelineConfig(runs_dir="R", penalties=("1,10",), seeds=2, penalty_seeds=1)
    stages = pipeline.stages(cfg)
    assert [s.name for s in stages] == ["monolithic", "reach", "avoid", "penalty 1,10"]
    assert stages[3].env_overrides == {"p_o": 1.0, "p_s": 10.0} and stages[3].runs_dir.endswith("po1_ps10")
    assert stages[3].run_config().env_overrides == ("p_o=1", "p_s=10") and stages[3].seeds == 1
    with pytest.raises(ValueError, match="penalties entry '1;10'"):
        pipeline.PipelineConfig(penalties=("1;10",))


def test_reward_margin_goes_to_every_stage_with_a_collision_penalty():
    stages = {s.name: s for s in pipeline.stages(pipeline.PipelineConfig(penalties=("1,10",), reward_margin=0.05))}
    assert stages["monolithic"].env_overrides == stages["avoid"].env_overrides == {"reward_margin": 0.05}
    assert stages["monolithic"].run_config().env_overrides == ("reward_margin=0.05",)
    assert stages["reach"].env_overrides == {}  # the reaching controller's reward has no R_o
    assert stages["penalty 1,10"].run_config().env_overrides == ("p_o=1", "p_s=10", "reward_margin=0.05")
    assert all(s.env_overrides == {} for s in pipeline.stages(pipeline.PipelineConfig(penalties=())))
    with pytest.raises(ValueError, match="reward_margin"):
        pipeline.PipelineConfig(reward_margin=-0.1)


def test_claims_compare_hybrid_with_monolithic():
    def rates(success, collision, std=0.01):
        return {k: {"mean": v, "std": std, "per_seed": [v] * 5} for k, v in (("success", success), ("collision", collision))}

    res = {"random": {"monolithic": rates(0.9, 0.05), "hybrid": rates(0.95, 0.02)},
           "scenarios": {"all": {"monolithic": rates(0.6, 0.2, std=0.3), "hybrid": rates(0.4, 0.2, std=0.3)}},
           "training": {"monolithic": {"wall_s": 100.0}, "reach": {"wall_s": 30.0}, "avoid": {"wall_s": 80.0}}}
    claims = pipeline.check_claims(res)
    assert [c["holds"] for c in claims] == [True, True, False, False, False]
    # 5 vs 3 points apart with a 1-point spread is clear; 20 points within a 30-point spread is not
    assert [c.get("clear") for c in claims] == [True, True, False, False, None]
    assert "less than 2 standard errors" in claims[2]["detail"]


def test_steps_to_and_run_seconds(tmp_path):
    rows = [{"steps": 4000, "episode_success": 0.1, "env_steps_per_s": 2000.0},
            {"steps": 8000, "episode_success": float("nan"), "env_steps_per_s": 1000.0},
            {"steps": 12000, "episode_success": 0.6, "env_steps_per_s": 4000.0}]
    assert pipeline.steps_to(rows, "episode_success", 0.5) == 12000
    assert pipeline.steps_to(rows, "episode_success", 0.9) != pipeline.steps_to(rows, "episode_success", 0.9)
    (tmp_path / "config.json").write_text(json.dumps({"agent": {"chunk_steps": 4000}, "run": {"num_seeds": 2}}))
    (tmp_path / "metrics.jsonl").write_text("\n".join(json.dumps(r) for r in rows) + "\n")
    assert run_seconds(tmp_path) == pytest.approx(8000 / 2000 + 8000 / 1000 + 8000 / 4000)


@pytest.mark.slow
def test_tiny_pipeline_writes_its_tables(tmp_path):
    out = tmp_path / "out"
    rc = pipeline.main(["--runs-dir", str(tmp_path / "runs"), "--out", str(out), "--seeds", "2",
                        "--mono-steps", "2000", "--reach-steps", "2000", "--avoid-steps", "2000",
                        "--eval-episodes", "2", "--penalties", "1,10", "--penalty-seeds", "1",
                        "--penalty-steps", "2000", "--no-video", "--no-progress"])
    assert rc == 0
    res = json.loads((out / "result.json").read_text())
    assert set(res["random"]) == {"monolithic", "hybrid", "reach alone", "avoid alone"}
    assert len(res["scenarios"]["per_scenario"]) == 5
    # the main run's 4,4 with its own budget, then the sweep's pairs with theirs
    assert [(r["p_o"], r["p_s"], r["steps"]) for r in res["penalties"]] == [(4.0, 4.0, 2000), (1.0, 10.0, 2000)]
    assert "The Panda study's finding" in (out / "result.md").read_text()
    assert (out / "training.png").exists() and res["meta"]["curves"] == "training.png"
    assert res["provenance"]["command"].startswith("python -m hrljax.pipelines.panda --runs-dir")


def test_make_train_uses_the_registered_panda_ddpg_settings_and_flags_still_win():
    from hrljax.agents.ddpg import DDPGConfig
    from hrljax.train import parse

    _, cfg = parse(["--env", "panda_reach_avoid", "--algo", "ddpg"])
    assert cfg == pipeline.ddpg_config("panda_reach_avoid", 400_000)  # the short command trains the study's
    assert (cfg.num_envs, cfg.updates_per_step, cfg.gamma, cfg.actor_lr) == (16, 8, 0.95, 1e-4)
    _, cfg = parse(["--env", "panda_avoid", "--algo", "ddpg"])  # the sub-controllers keep the actor's 1e-3
    assert cfg == pipeline.ddpg_config("panda_avoid", 400_000) and cfg.actor_lr == 1e-3
    assert {s.name: s.agent.actor_lr for s in pipeline.stages(pipeline.PipelineConfig(penalties=("1,10",)))} \
        == {"monolithic": 1e-4, "reach": 1e-3, "avoid": 1e-3, "penalty 1,10": 1e-4}
    _, cfg = parse(["--env", "panda_reach_avoid", "--algo", "ddpg", "--gamma", "0.9"])
    assert cfg.gamma == 0.9 and cfg.num_envs == 16
    _, cfg = parse(["--env", "point_maze", "--algo", "ddpg"])  # no registered settings: the generic ones
    assert cfg == DDPGConfig()
    assert hrljax.envs.train_defaults("panda_reach", "td3") == {}
