"""The orchard pipeline's pieces, one tiny stage end to end, and (slow) a tiny-budget run of the whole of it."""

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
    from hrljax.io.runs import find_runs, run_progress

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
    """What decides whether a kept evaluation is read back (`_row_inputs`)."""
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


@pytest.mark.slow
def test_a_tiny_budget_run_of_the_whole_pipeline_writes_its_table(tmp_path):
    """Every stage at a tiny budget (50-step episodes on the full task), then the same command
    again: it trains and evaluates nothing and writes the same table, which names the CPU. It
    traces and compiles 23 orchard programs (8 training chunks and their 8 inits, 6 evaluations,
    the video): about 200–400 s on 2 cores, so it is in `make test-slow`; the default suite has
    `test_the_pipeline_trains_a_tiny_stage_writes_its_record_and_skips_it_on_a_rerun`."""
    args = ["--runs-dir", str(tmp_path / "runs"), "--seeds", "2", "--worker-steps", "512", "--manager-steps", "512",
            "--flat-steps", "2048", "--episode-length", "50", "--eval-episodes", "1", "--no-progress"]
    assert pipeline.main([*args, "--out", str(tmp_path / "out")]) == 0
    saved = json.loads((tmp_path / "out" / "result.json").read_text())
    assert set(saved["results"]) == {"hddpg", "hppo", "ddpg", "ppo", "rule", "random"}
    assert len(saved["results"]["hddpg"]["return"]["per_seed"]) == 2
    assert all(row["steps"]["mean"] <= 50 for row in saved["results"].values())
    assert (tmp_path / "out" / "result.md").read_text().startswith("# Orchard harvesting")
    assert saved["meta"]["video"] is None or (tmp_path / "out" / saved["meta"]["video"]).stat().st_size > 0
    assert saved["meta"]["code"]["cpu"] == host_cpu() and host_cpu() in (tmp_path / "out" / "result.md").read_text()
    # a second call skips every finished stage and reads every row back (its timing included)
    assert pipeline.main([*args, "--out", str(tmp_path / "out2"), "--no-video"]) == 0
    again = json.loads((tmp_path / "out2" / "result.json").read_text())
    assert json.dumps(again["results"]) == json.dumps(saved["results"])


def _fake_row(cfg, name):
    """A table row without an evaluation: per-seed metrics that differ by row."""
    k = pipeline.ROWS.index(name)
    out = {m: np.full((2, 1), float(k)) for m in ("return", "picked", "collision", "human_collision",
                                                   "base_travel", "arm_path")}
    return pipeline.summarise({**out, "length": np.full((2, 1), 10.0)}, 0.01)


def test_the_pipeline_trains_a_tiny_stage_writes_its_record_and_skips_it_on_a_rerun(tmp_path, monkeypatch, capsys):
    """The default suite's end-to-end check (the whole pipeline is in `make test-slow`): the
    real `main` with one real training stage (DDPG on a probe env, 64 env steps, through the
    pipeline's own stage function) and the six table rows
    stubbed; it writes `result.json` (with its provenance and run paths relative to the
    working directory), `result.md` and the curves into `--out`, prints the table and the
    files, and a rerun skips the finished stage."""
    from hrljax.agents.ddpg import DDPGConfig
    from hrljax.pipelines.stages import Stage
    from hrljax.pipelines.tasks import Task

    tiny = DDPGConfig(num_envs=2, total_steps=64, chunk_steps=32, learning_starts=16, batch_size=8,
                      actor_hidden=(8,), critic_hidden=(8,), buffer_size=128)

    def few(cfg):
        stage = Stage("probe_obs_action/ddpg", "probe_obs_action", "ddpg", tiny, runs_dir=cfg.runs_dir)
        return [Task("train probe_obs_action/ddpg", pipeline._train, (cfg, stage))] + [
            Task(f"evaluate {row}", _fake_row, (cfg, row), ("train probe_obs_action/ddpg",)) for row in pipeline.ROWS]

    monkeypatch.setattr(pipeline, "tasks", few)
    monkeypatch.chdir(tmp_path)
    args = ["--runs-dir", "runs", "--out", "record", "--jobs", "1", "--no-video", "--no-progress"]
    assert pipeline.main(args) == 0
    saved = json.loads((tmp_path / "record" / "result.json").read_text())
    assert saved["provenance"]["command"] == "python -m hrljax.pipelines.orchard " + " ".join(args)
    assert set(saved["provenance"]["versions"]) >= {"jax", "jaxlib", "mujoco", "numpy"}
    assert len(saved["provenance"]["loadavg"]) == 3 and saved["provenance"]["cpu"] == host_cpu()
    run = saved["meta"]["runs"]["probe_obs_action/ddpg"]
    assert run.startswith("runs/probe_obs_action/ddpg/") and (tmp_path / run / "checkpoints").is_dir()
    assert saved["results"]["rule"]["return"]["mean"] == 4.0 and saved["meta"]["curves"] == "curves.png"
    assert (tmp_path / "record" / "curves.png").stat().st_size > 0
    assert (tmp_path / "record" / "result.md").read_text().startswith("# Orchard harvesting")
    printed = capsys.readouterr()
    assert "| hddpg |" in printed.out and "wrote record/:" in printed.out and "  result.json" in printed.out
    assert pipeline.main(args) == 0  # the stage's run is found finished and not trained again
    assert "probe_obs_action/ddpg: finished run" in capsys.readouterr().err
    assert json.loads((tmp_path / "record" / "result.json").read_text())["meta"]["runs"] == saved["meta"]["runs"]


@pytest.mark.parametrize("module", ["orchard", "panda"])
def test_a_pipelines_default_out_lies_under_runs(module):
    """`make train` never writes the committed record: with no flags a pipeline's `--out` is
    under `runs/` (`make reproduce STUDY=<study>` passes `--out benchmarks/<study>`)."""
    import importlib

    mod = importlib.import_module(f"hrljax.pipelines.{module}")
    cfg = mod.parse([])
    assert pathlib.PurePosixPath(cfg.out).parts[0] == "runs" and not pathlib.PurePosixPath(cfg.out).is_absolute()
    assert cfg.runs_dir == "runs"
    assert mod.parse(["--out", f"benchmarks/{module}"]).out == f"benchmarks/{module}"


def test_an_mp4_is_encoded_without_forking_this_jax_process(tmp_path):
    """imageio-ffmpeg starts ffmpeg with a `preexec_fn`, so `subprocess` forks; in a process
    that runs JAX, JAX warns that the fork may deadlock. `hrljax.video.write_frames`
    encodes in a spawned child, so no such warning comes from here."""
    import warnings

    import imageio_ffmpeg

    from hrljax.video import write_frames

    jax.block_until_ready(jnp.ones(3) + 1)  # JAX's backend is up (and its fork warning armed)
    frames = np.zeros((4, 32, 48, 3), np.uint8)
    frames[:, :, :16] = 255
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        write_frames(tmp_path / "clip.mp4", frames, fps=10)
    assert not [w for w in caught if "fork" in str(w.message)]
    assert imageio_ffmpeg.count_frames_and_secs(str(tmp_path / "clip.mp4"))[0] == 4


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
    # the stages train without bars of their own: the pipeline's bar is the only one
    assert all(not t.args[0].progress for t in tasks.values())
    assert all(not t.args[0].progress for t in pipeline.tasks(pipeline.PipelineConfig(jobs=1)))
    with pytest.raises(ValueError, match="jobs=0"):
        pipeline.PipelineConfig(jobs=0)


def test_env_set_and_episode_length_reach_the_full_task_stages_and_rows_but_not_the_workers(monkeypatch):
    """`--env-set` overrides the full task's env (managers, flat baselines, rule, random), never
    the workers' envs; without it every stage trains on the defaults."""
    seen = []
    monkeypatch.setattr(pipeline.stages_lib, "run_stage", lambda stage, **k: seen.append(stage))
    cfg = pipeline.PipelineConfig(runs_dir="runs", env_set=("touch_penalty=3", "observe_humans=true"))
    for stage in pipeline.stages(cfg):
        pipeline.run_stage(cfg, stage)
    for stage in seen:
        assert stage.env_overrides == ({"touch_penalty": 3, "observe_humans": True} if stage.env == "orchard"
                                       else {}), stage.name
        # what the run trains on: the same overrides as RunConfig's KEY=VALUE strings
        assert stage.run_config().env_overrides == (cfg.env_set if stage.env == "orchard" else ()), stage.name
    assert sum(stage.env == "orchard" for stage in seen) == 4
    made = []
    monkeypatch.setattr(pipeline, "evaluate_policy", lambda env, *a: made.append(env.unwrapped.config))
    pipeline._evaluate(cfg, "random", None)
    assert made[0].touch_penalty == 3.0 and made[0].observe_humans is True
    plain = {s.name: s for s in pipeline.stages(pipeline.PipelineConfig(runs_dir="runs"))}
    assert plain["orchard/hddpg"].env_overrides == {} and plain["orchard/hddpg"].run_config().env_overrides == ()
    # a shorter time limit reaches the full task's stages and rows too, not the workers'
    short = pipeline.PipelineConfig(runs_dir="runs", episode_length=300)
    by_name = {s.name: s for s in pipeline.stages(short)}
    assert by_name["orchard/ppo"].run_config().env_overrides == ("episode_length=300",)
    assert by_name["orchard_base_avoid/ddpg"].env_overrides == {}
    pipeline._evaluate(short, "random", None)
    assert made[1].episode_length == 300
    with pytest.raises(ValueError, match="episode_length"):
        pipeline.PipelineConfig(env_set=("episode_length=300",))
    with pytest.raises(ValueError, match="env_set.*KEY=VALUE"):
        pipeline.PipelineConfig(env_set=("touch_penalty",))


def test_make_video_picks_the_models_first_camera_and_names_the_cameras_of_a_wrong_one():
    from hrljax.video import camera_of

    assert camera_of(hrljax.make("orchard").mj_model, None) == "overview"
    assert camera_of(hrljax.make("point_push").mj_model, None) == "top"
    assert camera_of(hrljax.make("point_push").mj_model, "-1") == -1 and camera_of(hrljax.make("point_push").mj_model, "0") == 0
    with pytest.raises(ValueError, match=r"camera 'overview': the model has \['top'\] \(or -1"):
        camera_of(hrljax.make("point_push").mj_model, "overview")
    with pytest.raises(ValueError, match="camera '3'"):
        camera_of(hrljax.make("point_push").mj_model, "3")
