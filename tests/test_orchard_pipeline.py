"""The orchard pipeline's pieces, and a tiny-budget run of the whole of it."""

from __future__ import annotations

import dataclasses
import json
import math
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hrljax
from hrljax.agents.hrl.pretrained import load_workers
from hrljax.envs.orchard import OBS_BLOCKS, TASK_ACTIONS
from hrljax.pipelines import orchard as pipeline
from hrljax.runtime import host_cpu


def test_the_orchard_declares_its_four_workers_over_the_documented_blocks():
    workers = hrljax.make("orchard").workers
    assert [w.name for w in workers] == ["arm_reach", "arm_avoid", "base_reach", "base_avoid"]
    for w in workers:
        assert w.obs_index == tuple(range(*OBS_BLOCKS[w.name])) and w.action_index == TASK_ACTIONS[w.name]
        worker_env = hrljax.make(w.env)
        assert (worker_env.observation_size, worker_env.action_size) == (len(w.obs_index), len(w.action_index))
    assert hrljax.make("orchard_arm_reach").workers is None


def test_hddpg_without_trained_workers_says_which_and_how(tmp_path):
    with pytest.raises(ValueError, match=r"arm_reach.*make train ENV=orchard_arm_reach ALGO=ddpg"):
        load_workers(hrljax.make("orchard"), str(tmp_path))
    with pytest.raises(ValueError, match="point_maze.*declares no pre-trained workers"):
        load_workers(hrljax.make("point_maze"), str(tmp_path))


def _fake_run(base, env: str, algo: str, name: str, chunks: list[int], total_steps: int = 300, chunk_steps: int = 100):
    """A run directory with a config and empty checkpoint folders: all that picking a run reads."""
    run_dir = base / env / algo / name
    for c in chunks:
        (run_dir / "checkpoints" / str(c)).mkdir(parents=True)
    (run_dir / "config.json").write_text(json.dumps(
        {"run": {"env": env, "algo": algo}, "agent": {"total_steps": total_steps, "chunk_steps": chunk_steps}}))
    return run_dir


def test_workers_come_from_finished_runs_only(tmp_path):
    from hrljax.eval.runs import find_runs, run_progress

    old = _fake_run(tmp_path, "orchard_arm_reach", "ddpg", "20260101-000000", [2, 3])
    new = _fake_run(tmp_path, "orchard_arm_reach", "ddpg", "20260102-000000", [1])  # stopped at 1 of 3
    assert run_progress(old) == (3, 3) and run_progress(new) == (1, 3)
    assert find_runs(tmp_path, "orchard_arm_reach", ["ddpg"]) == [new]
    assert find_runs(tmp_path, "orchard_arm_reach", ["ddpg"], finished=True) == [old]
    with pytest.raises(ValueError, match=r"arm_reach.*stopped at chunk 1/3.*--resume .*20260102"):
        _fake_run(tmp_path / "only", "orchard_arm_reach", "ddpg", "20260102-000000", [1])
        load_workers(hrljax.make("orchard"), str(tmp_path / "only"))


def test_claims_and_table_handle_agents_that_picked_nothing():
    row = lambda ret, travel, spa: {  # noqa: E731
        "return": {"mean": ret, "std": 0.0}, "base_travel_m": {"mean": travel, "std": 0.0},
        "steps_per_apple": {"mean": spa, "std": 0.0},
        **{c: {"mean": 0.0, "std": 0.0} for c in ("apples", "collisions", "human_collisions", "arm_path_m",
                                                 "wall_s_per_episode")}}
    results = {"hddpg": row(5.0, 3.0, 100.0), "hppo": row(1.0, 2.0, math.nan), "ddpg": row(2.0, 9.0, 150.0),
               "ppo": row(0.0, 4.0, math.nan), "random": row(-9.0, 1.0, math.nan),
               "rule": row(9.0, 0.5, 50.0)}
    claims = {c["measure"]: c for c in pipeline.check_claims(results)}
    assert claims["reward gain"]["holds"] and claims["execution time"]["holds"]  # the rule is not a contender
    assert not claims["travel distance"]["holds"] and claims["travel distance"]["best"] == "hppo"  # random excluded
    md = pipeline.markdown(results, {"seeds": 1, "eval_episodes": 1, "episode_length": 5, "wall_s": 1.0, "cpus": 2,
                                     "claims": list(claims.values())})
    assert "| hppo |" in md and "–" in md


def test_the_harvest_rule_drives_reaches_and_avoids_from_the_observation():
    from hrljax.envs.orchard import WORKER_ORDER, harvest_rule
    from hrljax.envs.orchard.orchard import SENSE_ARM, SENSE_BASE

    assert [w.name for w in hrljax.make("orchard").workers] == list(WORKER_ORDER)
    clear = np.zeros(49, np.float32)
    clear[OBS_BLOCKS["arm_avoid"][0]:OBS_BLOCKS["arm_avoid"][0] + 6] = 1.0  # links 1 m from anything
    clear[OBS_BLOCKS["base_avoid"][0]] = 1.0  # platform 2 m from anything

    def case(arrived, d_link, d_base):
        obs = clear.copy()
        obs[OBS_BLOCKS["base_reach"][0]] = arrived
        obs[OBS_BLOCKS["arm_avoid"][0] + 3] = d_link / SENSE_ARM
        obs[OBS_BLOCKS["base_avoid"][0]] = d_base / SENSE_BASE
        return obs

    cases = {(0.0, 1.0, 2.0): "base_reach", (1.0, 1.0, 2.0): "arm_reach", (0.0, 1.0, 0.2): "base_avoid",
             (1.0, 1.0, 0.2): "arm_reach",  # arrived: the platform stays, whatever is near it
             (1.0, 0.05, 2.0): "arm_avoid", (0.0, 0.05, 2.0): "arm_avoid", (0.0, 0.05, 0.2): "base_avoid"}
    obs = jnp.asarray(np.stack([case(*c) for c in cases]))
    got = [WORKER_ORDER[int(i)] for i in harvest_rule(obs)]
    assert got == list(cases.values())


def test_a_row_depends_on_its_run_checkpoint_and_for_the_managers_and_rule_on_the_workers(tmp_path):
    """What decides whether a kept evaluation is read back (``_row_inputs``)."""
    workers = [_fake_run(tmp_path, spec.env, "ddpg", "20260101-000000", [1, 2, 3])
               for spec in hrljax.make("orchard").unwrapped.workers]
    hddpg = _fake_run(tmp_path, "orchard", "hddpg", "20260102-000000", [1])
    cfg = pipeline.PipelineConfig(runs_dir=str(tmp_path), eval_episodes=3)
    row = pipeline._row_inputs(cfg, "hddpg", str(hddpg))
    assert row["run"]["dir"] == str(hddpg.resolve()) and row["run"]["checkpoint"][0] == "1"
    assert [w["dir"] for w in row["workers"]] == [str(w.resolve()) for w in workers]
    (hddpg / "checkpoints" / "2").mkdir()
    assert pipeline._row_inputs(cfg, "hddpg", str(hddpg))["run"]["checkpoint"][0] == "2"
    random = pipeline._row_inputs(cfg, "random", None)
    assert "workers" not in random and random["seeds"] == cfg.seeds and random["eval_episodes"] == 3
    assert "workers" in pipeline._row_inputs(cfg, "rule", None)
    assert pipeline._row_inputs(dataclasses.replace(cfg, eval_episodes=4), "random", None) != random
    with pytest.raises(RuntimeError, match="orchard/ddpg: no finished run of this stage"):
        pipeline._trained_run(cfg, "orchard", "ddpg")


def test_a_tiny_budget_run_of_the_whole_pipeline_writes_its_table(tmp_path):
    """Every stage at a tiny budget (50-step episodes on the full task), then the same command
    again: it trains and evaluates nothing and writes the same table, which names the CPU.

    In ``make test``, as issue 6 lists it. It traces and compiles 23 orchard programs (8 training
    chunks and their 8 inits, 6 evaluations, the video). On session 35's machine (AMD EPYC, family
    26, AVX-512) it took 200 s inside a cold clean-clone ``bash .ci/run`` whose ``make test`` took
    398 s (282 s without it). On session 34's older machine it took 411 s, and ``make test`` with it
    781–1061 s, past the 15-minute limit in a slow hour, so it was in ``make test-slow`` there
    (``benchmarks/test_times/session3[45]_*``)."""
    args = ["--runs-dir", str(tmp_path / "runs"), "--seeds", "2", "--worker-steps", "512", "--manager-steps", "512",
            "--flat-steps", "2048", "--episode-length", "50", "--eval-episodes", "1", "--no-progress"]
    assert pipeline.main([*args, "--out", str(tmp_path / "out")]) == 0
    saved = json.loads((tmp_path / "out" / "orchard.json").read_text())
    assert set(saved["results"]) == {"hddpg", "hppo", "ddpg", "ppo", "rule", "random"}
    assert len(saved["results"]["hddpg"]["return"]["per_seed"]) == 2
    assert all(row["steps"]["mean"] <= 50 for row in saved["results"].values())
    assert (tmp_path / "out" / "orchard.md").read_text().startswith("# Orchard harvesting")
    assert saved["meta"]["video"] is None or pathlib.Path(saved["meta"]["video"]).stat().st_size > 0
    assert saved["meta"]["code"]["cpu"] == host_cpu() and host_cpu() in (tmp_path / "out" / "orchard.md").read_text()
    # a second call skips every finished stage and reads every row back (its timing included)
    assert pipeline.main([*args, "--out", str(tmp_path / "out2"), "--no-video"]) == 0
    again = json.loads((tmp_path / "out2" / "orchard.json").read_text())
    assert json.dumps(again["results"]) == json.dumps(saved["results"])


def test_video_renders_a_recorded_episode_to_gif(tmp_path):
    import imageio.v2 as imageio

    from hrljax.video import record_episode, render

    env = hrljax.make("point_maze", episode_length=20)
    episode = record_episode(env, lambda obs, key: jax.random.uniform(key, (2,), minval=-1, maxval=1),
                             jax.random.PRNGKey(0))
    assert episode["qpos"].shape == (20, env.mj_model.nq) and episode["metrics"]["length"] == 20
    path = render(env, episode, tmp_path / "episode.gif", max_frames=4, height=48, width=64)
    frames = imageio.mimread(path)
    assert len(frames) == 4 and frames[0].shape[:2] == (48, 64)
    assert not np.array_equal(frames[0], frames[3])  # the point moved


def test_make_train_env_orchard_runs_the_pipeline():
    import subprocess

    root = pathlib.Path(__file__).resolve().parents[1]
    dry = lambda *args: subprocess.run(["make", "-s", "-n", "train", *args], cwd=root, capture_output=True,  # noqa: E731
                                       text=True, check=True).stdout
    assert "-m hrljax.pipelines.orchard" in dry("ENV=orchard")
    assert "-m hrljax.train --env orchard --algo hddpg" in dry("ENV=orchard", "ALGO=hddpg")
    assert "--algo td3" in dry("ENV=point_maze")


def test_the_managers_wait_for_the_four_workers_and_each_evaluation_for_its_training():
    cfg = pipeline.PipelineConfig(runs_dir="runs", jobs=2)
    tasks = {t.name: t for t in pipeline.tasks(cfg)}
    workers = tuple(f"train {spec.env}/ddpg" for spec in hrljax.make("orchard").unwrapped.workers)
    assert len(workers) == 4 and all(w in tasks for w in workers)
    assert tasks["train orchard/hddpg"].after == tasks["train orchard/hppo"].after == workers
    trainings = [name for name in tasks if name.startswith("train ")]
    assert all(not tasks[name].after for name in trainings if name not in ("train orchard/hddpg", "train orchard/hppo"))
    for algo in ("hddpg", "hppo", "ddpg", "ppo"):
        assert tasks[f"evaluate {algo}"].after == (f"train orchard/{algo}",)
    assert tasks["evaluate rule"].after == workers and tasks["evaluate random"].after == ()
    assert tasks["video"].after == ("train orchard/hddpg",)
    assert "video" not in {t.name for t in pipeline.tasks(dataclasses.replace(cfg, video=False))}
    # the children train without progress bars (they would overwrite each other); one job keeps them
    assert all(not t.args[0].progress for t in tasks.values())
    assert all(t.args[0].progress for t in pipeline.tasks(pipeline.PipelineConfig(jobs=1)))
    with pytest.raises(ValueError, match="jobs=0"):
        pipeline.PipelineConfig(jobs=0)


def test_env_set_and_episode_length_reach_the_full_task_stages_and_rows_but_not_the_workers(monkeypatch):
    """``--env-set`` overrides the full task's env (managers, flat baselines, rule, random), never
    the workers' envs; without it every stage trains on the defaults."""
    seen = []
    monkeypatch.setattr(pipeline.stages_lib, "run_stage", lambda runs, env, algo, *a, env_overrides=(), **k:
                        seen.append((env, algo, env_overrides)))
    cfg = pipeline.PipelineConfig(runs_dir="runs", env_set=("touch_penalty=3", "observe_humans=true"))
    for env, algo, seeds, agent_config in pipeline.stages(cfg):
        pipeline.run_stage(cfg, env, algo, seeds, agent_config)
    for env, algo, overrides in seen:
        assert overrides == (cfg.env_set if env == "orchard" else ()), (env, algo)
    assert sum(env == "orchard" for env, _, _ in seen) == 4
    made = []
    monkeypatch.setattr(pipeline, "evaluate_policy", lambda env, *a: made.append(env.unwrapped.config))
    pipeline._evaluate(cfg, "random", None)
    assert made[0].touch_penalty == 3.0 and made[0].observe_humans is True
    seen.clear()
    plain = pipeline.PipelineConfig(runs_dir="runs")
    pipeline.run_stage(plain, "orchard", "hddpg", 1, None)
    assert seen == [("orchard", "hddpg", ())]
    # a shorter time limit reaches the full task's stages and rows too, not the workers'
    short = pipeline.PipelineConfig(runs_dir="runs", episode_length=300)
    pipeline.run_stage(short, "orchard", "ppo", 1, None)
    pipeline.run_stage(short, "orchard_base_avoid", "ddpg", 1, None)
    assert seen[1:] == [("orchard", "ppo", ("episode_length=300",)), ("orchard_base_avoid", "ddpg", ())]
    pipeline._evaluate(short, "random", None)
    assert made[1].episode_length == 300
    with pytest.raises(ValueError, match="episode_length"):
        pipeline.PipelineConfig(env_set=("episode_length=300",))


def test_make_video_picks_the_models_first_camera_and_names_the_cameras_of_a_wrong_one():
    from hrljax.video import camera_of

    assert camera_of(hrljax.make("orchard").mj_model, None) == "overview"
    assert camera_of(hrljax.make("point_push").mj_model, None) == "top"
    assert camera_of(hrljax.make("point_push").mj_model, "-1") == -1 and camera_of(hrljax.make("point_push").mj_model, "0") == 0
    with pytest.raises(ValueError, match=r"camera 'overview': the model has \['top'\] \(or -1"):
        camera_of(hrljax.make("point_push").mj_model, "overview")
    with pytest.raises(ValueError, match="camera '3'"):
        camera_of(hrljax.make("point_push").mj_model, "3")
