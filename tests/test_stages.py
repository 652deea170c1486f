"""Pipeline stages (hrljax.pipelines.stages): skip a finished stage, and stop the whole pipeline
on SIGTERM instead of running every later stage for one chunk."""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys
import time

import pytest

import hrljax.runner
from hrljax.agents.ddpg import DDPGConfig
from hrljax.pipelines.stages import Stage, run_stage
from hrljax.pipelines.tasks import Task, run_tasks

TINY = DDPGConfig(num_envs=2, total_steps=64, chunk_steps=32, learning_starts=16, batch_size=8,
                  actor_hidden=(8,), critic_hidden=(8,), buffer_size=128)


def _stage(tmp_path, agent=TINY, log=lambda m: None, env_overrides=None) -> pathlib.Path:
    """`run_stage` of DDPG on a probe env under `tmp_path`, without a bar; its run directory."""
    stage = Stage("probe", "probe_obs_action", "ddpg", agent, env_overrides=env_overrides or {}, runs_dir=str(tmp_path))
    return run_stage(stage, progress=False, log=log).run_dir


def test_a_finished_stage_is_skipped_with_a_note_when_other_code_trained_it(tmp_path):
    from hrljax.io.logging import code_fingerprint

    first = _stage(tmp_path, TINY, log=lambda m: None)
    lines = []
    again = _stage(tmp_path, TINY, log=lines.append)
    assert again == first and "skipping" in lines[0] and len(lines) == 1
    saved = json.loads((first / "config.json").read_text())
    assert [entry["source"] for entry in saved["code"]] == [code_fingerprint()["source"]]
    saved["code"][-1]["source"] = "0" * 16  # as if trained before an edit
    (first / "config.json").write_text(json.dumps(saved))
    lines.clear()
    assert _stage(tmp_path, TINY, log=lines.append) == first
    assert "skipping" in lines[0] and "trained by other code (source 0000000000000000" in lines[1]
    del saved["code"]  # a run saved before runs recorded their code: no note
    (first / "config.json").write_text(json.dumps(saved))
    lines.clear()
    _stage(tmp_path, TINY, log=lines.append)
    assert len(lines) == 1


def test_a_resume_under_other_code_appends_it_to_the_runs_code_history(tmp_path, monkeypatch):
    from hrljax.io import logging as records

    now = records.code_fingerprint()
    assert records.code_history(tmp_path, 0) == [{"from_chunk": 0, **now}]  # a new run
    (tmp_path / "config.json").write_text(json.dumps({"code": [{"from_chunk": 0, **now}]}))
    assert records.code_history(tmp_path, 3) == [{"from_chunk": 0, **now}]  # resumed by the same code
    edited = {**now, "source": "f" * 16}
    monkeypatch.setattr(records, "code_fingerprint", lambda: edited)
    assert records.code_history(tmp_path, 3) == [{"from_chunk": 0, **now}, {"from_chunk": 3, **edited}]
    (tmp_path / "config.json").write_text('{"run": ')  # cut short: the history starts again
    assert records.code_history(tmp_path, 3) == [{"from_chunk": 3, **edited}]
    records.write_config(tmp_path, code=records.code_history(tmp_path, 3))
    assert json.loads((tmp_path / "config.json").read_text())["code"][0]["source"] == "f" * 16
    assert not (tmp_path / "config.json.tmp").exists()


def test_a_stage_with_other_settings_is_trained_afresh(tmp_path):
    """Another agent config (here observation normalisation) is not the finished run's stage; a
    field the saved run predates counts as its default."""
    import dataclasses
    import json

    first = _stage(tmp_path, TINY, log=lambda m: None)
    other = _stage(tmp_path, dataclasses.replace(TINY, normalise_obs=True), log=lambda m: None)
    assert other != first
    saved = json.loads((other / "config.json").read_text())
    del saved["agent"]["normalise_obs"]  # as written before the field existed: it means False
    (other / "config.json").write_text(json.dumps(saved))
    lines = []
    assert _stage(tmp_path, TINY, log=lines.append) == other
    assert "skipping" in lines[0]


def test_sigterm_during_a_stage_stops_the_pipeline(tmp_path, monkeypatch):
    monkeypatch.setattr(hrljax.runner._Stop, "requested", True)  # as if SIGTERM arrived mid-stage
    lines = []
    with pytest.raises(SystemExit) as stop:
        _stage(tmp_path, TINY, log=lines.append)
    assert stop.value.code == 0 and "run the same command again to resume" in lines[-1]
    assert list((tmp_path / "probe_obs_action" / "ddpg").glob("*/checkpoints/1"))


def test_a_stage_is_reused_by_its_resolved_env_config(tmp_path):
    """An override naming a default resolves to the finished run's env config, so it is reused; a
    run saved under another registered default (here `reward_scale` 2) is trained afresh."""
    import json

    first = _stage(tmp_path, TINY, log=lambda m: None)
    saved = json.loads((first / "config.json").read_text())
    assert saved["env"]["reward_scale"] == 1.0
    lines = []
    same = _stage(tmp_path, TINY, log=lines.append,
                     env_overrides={"reward_scale": 1.0})
    assert same == first and "skipping" in lines[0]
    # a field the run predates (its env config gained it since) counts as that field's default
    older = json.loads(json.dumps(saved))
    newer_field = next(k for k in older["env"] if k != "reward_scale")
    del older["env"][newer_field]
    (first / "config.json").write_text(json.dumps(older))
    lines.clear()
    assert _stage(tmp_path, TINY, log=lines.append) == first and "skipping" in lines[0]
    saved["env"]["reward_scale"] = 2.0  # as if the registry's default had been 2 when it trained
    (first / "config.json").write_text(json.dumps(saved))
    assert _stage(tmp_path, TINY, log=lambda m: None) != first


def _mark(folder: str, name: str, needs: tuple[str, ...]) -> str:
    """A task: fails unless every file in `needs` exists, then writes its own."""
    missing = [n for n in needs if not (pathlib.Path(folder) / n).exists()]
    if missing:
        raise RuntimeError(f"{name} started before {missing}")
    (pathlib.Path(folder) / name).write_text(name)
    return name.upper()


@pytest.mark.parametrize("jobs", [1, 2])
def test_tasks_run_after_their_dependencies_in_this_or_child_processes(tmp_path, jobs):
    folder = str(tmp_path)
    tasks = [Task("c", _mark, (folder, "c", ("a", "b")), after=("a", "b")),
             Task("a", _mark, (folder, "a", ())), Task("b", _mark, (folder, "b", ("a",)), after=("a",))]
    with pytest.raises(ValueError, match="unknown dependencies"):
        run_tasks([*tasks, Task("d", _mark, (folder, "d", ()), after=("e",))], jobs, progress=False)
    with pytest.raises(ValueError, match="wait on each other"):
        run_tasks([Task("p", _mark, (folder, "p", ()), after=("q",)), Task("q", _mark, (folder, "q", ()), after=("p",))],
                  jobs, progress=False)
    results, seconds = run_tasks(tasks, jobs, log=lambda _: None, progress=False)
    assert results == {"a": "A", "b": "B", "c": "C"} and set(seconds) == {"a", "b", "c"}
    if jobs == 2:  # a failing child names its task
        with pytest.raises(RuntimeError, match="task 'x' failed: RuntimeError: x started before"):
            run_tasks([Task("x", _mark, (folder, "x", ("nothing",)))], 2, log=lambda _: None, progress=False)


def _wait_for_stop(folder: str) -> None:
    """A task: writes its pid, then waits for a `stop` file (at most 120 s) or, as a training
    stage does, catches SIGTERM and returns normally."""
    import signal

    stopped = []
    signal.signal(signal.SIGTERM, lambda *_: stopped.append(True))
    (pathlib.Path(folder) / "pid").write_text(str(os.getpid()))
    for _ in range(600):
        if stopped or (pathlib.Path(folder) / "stop").exists():
            return
        time.sleep(0.2)


def _running(pid: int) -> bool:
    """Whether process `pid` exists and is not a zombie (an orphan's zombie may wait unreaped)."""
    try:
        return pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_killed_pipeline_takes_its_child_processes_with_it(tmp_path):
    code = ("import sys; from hrljax.pipelines.tasks import Task, run_tasks; from tests.test_stages import _wait_for_stop; "
            "run_tasks([Task('wait', _wait_for_stop, (sys.argv[1],))], 2, progress=False)")
    root = pathlib.Path(__file__).resolve().parents[1]
    parent = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], cwd=root)
    try:
        for _ in range(600):  # the child imports hrljax first
            if (tmp_path / "pid").exists() or parent.poll() is not None:
                break
            time.sleep(0.2)
        child = int((tmp_path / "pid").read_text())
        assert _running(child)
        parent.kill()  # SIGKILL: no handler of the pipeline's runs
        parent.wait()
        for _ in range(150):
            if not _running(child):
                break
            time.sleep(0.2)
        assert not _running(child), "the task's process outlived the pipeline"
    finally:
        (tmp_path / "stop").write_text("")
        parent.kill()


def test_a_kept_result_is_read_back_only_for_the_same_inputs_and_code(tmp_path, monkeypatch):
    import math

    from hrljax.pipelines import stages
    from hrljax.pipelines.stages import kept_result

    path, calls, lines = tmp_path / "rows" / "hddpg.json", [], []

    def compute():
        calls.append(1)
        return {"apples": 4.5, "steps_per_apple": math.nan, "per_seed": [1.0, 2.0]}

    inputs = {"run": {"dir": "/r", "checkpoint": ["3", 17]}, "episodes": 2, "overrides": ("a=1",)}
    first = kept_result(path, inputs, compute, log=lines.append)
    again = kept_result(path, {**inputs, "overrides": ["a=1"]}, compute, log=lines.append)  # a tuple reads back as a list
    assert len(calls) == 1 and "skipping" in lines[-1]
    assert again["apples"] == first["apples"] == 4.5 and math.isnan(again["steps_per_apple"])
    kept_result(path, {**inputs, "run": {"dir": "/r", "checkpoint": ["4", 18]}}, compute)  # a newer checkpoint
    assert len(calls) == 2
    kept_result(path, {**inputs, "run": {"dir": "/r", "checkpoint": ["4", 18]}}, compute, fresh=True)
    assert len(calls) == 3
    path.write_text('{"inputs": ')  # a file cut short is computed again, not an error
    kept_result(path, inputs, compute)
    assert len(calls) == 4 and not path.with_name(path.name + ".tmp").exists()
    kept_result(path, inputs, compute)
    assert len(calls) == 4
    saved = json.loads(path.read_text())["inputs"]["code"]
    assert saved == stages.code_fingerprint() and {"source", "jax", "mujoco", "xla_flags", "cpu"} <= set(saved)
    # a result computed by other code is computed again
    monkeypatch.setattr(stages, "code_fingerprint", lambda: {**saved, "source": "0" * 16})
    kept_result(path, inputs, compute)
    assert len(calls) == 5


def test_the_source_digest_changes_with_every_py_and_xml_file_and_nothing_else(tmp_path):
    from hrljax.io.logging import source_digest

    (tmp_path / "pkg" / "sub").mkdir(parents=True)
    (tmp_path / "models").mkdir()
    (tmp_path / "pkg" / "sub" / "a.py").write_text("x = 1\n")
    (tmp_path / "models" / "m.xml").write_text("<mujoco/>\n")
    digest = lambda: source_digest(tmp_path, ("pkg", "models"))  # noqa: E731
    first = digest()
    (tmp_path / "pkg" / "sub" / "a.cpython-311.pyc").write_bytes(b"\0")
    (tmp_path / "models" / "notes.txt").write_text("not code")
    assert digest() == first
    (tmp_path / "pkg" / "sub" / "a.py").write_text("x = 2\n")
    second = digest()
    (tmp_path / "models" / "m.xml").write_text("<mujoco model='m'/>\n")
    assert len({first, second, digest()}) == 3
    (tmp_path / "pkg" / "sub" / "a.py").rename(tmp_path / "pkg" / "b.py")  # same bytes, another file
    assert digest() not in {first, second}


def test_a_workers_folder_is_the_same_however_it_is_spelt(tmp_path, monkeypatch):
    """A manager trained with `workers_dir="runs"` from the repository root is the stage of a
    pipeline given that folder's absolute path (and the orchard's stages save it absolute)."""
    import dataclasses

    from hrljax.agents.hrl.pretrained import HDDPGConfig
    from hrljax.io.logging import jsonable
    from hrljax.pipelines import orchard
    from hrljax.pipelines.stages import _same_config

    monkeypatch.chdir(tmp_path)
    (tmp_path / "runs").mkdir()
    saved = jsonable(HDDPGConfig(workers_dir="runs"))
    assert _same_config(saved, HDDPGConfig(workers_dir=str(tmp_path / "runs")))
    assert _same_config(saved, HDDPGConfig(workers_dir="./runs/"))
    assert not _same_config(saved, HDDPGConfig(workers_dir=str(tmp_path / "other")))
    config = HDDPGConfig(workers_dir="runs")
    assert not _same_config(saved, dataclasses.replace(config, learner=dataclasses.replace(config.learner, gamma=0.5)))
    hddpg = next(s.agent for s in orchard.stages(orchard.PipelineConfig(runs_dir="runs")) if s.algo == "hddpg")
    assert hddpg.workers_dir == str(tmp_path / "runs")


def test_a_stages_env_overrides_become_run_config_strings_that_read_back_to_them(tmp_path):
    from hrljax.pipelines.stages import StageResult, override_text
    from hrljax.runner import parse_overrides

    stage = Stage("penalty 1,10", "panda_reach_avoid", "ddpg", TINY, seeds=2,
                  env_overrides={"p_o": 1.0, "p_s": 10.0, "tau_o": 0.05})
    run = stage.run_config(progress=False)
    assert run.env_overrides == ("p_o=1", "p_s=10", "tau_o=0.05") and run.num_seeds == 2 and run.eval_every == 0
    assert (run.env_config().p_o, run.env_config().tau_o) == (1.0, 0.05)
    for key, value in (("observe_humans", True), ("reward", "squared_du"), ("name", "3"), ("tau_o", 1e-7),
                       ("steps", 300)):
        text = override_text(key, value)
        assert parse_overrides((text,)) == {key: value}, text
    assert override_text("observe_humans", True) == "observe_humans=true"
    with pytest.raises(ValueError, match="Stage.seeds=0"):
        Stage("s", "probe_obs_action", "ddpg", TINY, seeds=0)
    with pytest.raises(ValueError, match="not env config field names"):
        Stage("s", "probe_obs_action", "ddpg", TINY, env_overrides={"p_o=1": 1})
    with pytest.raises(ValueError, match="p_x"):
        Stage("s", "panda_reach_avoid", "ddpg", TINY, env_overrides={"p_x": 1}).run_config()
    (tmp_path / "config.json").write_text(json.dumps({"agent": {"chunk_steps": 32}, "run": {"num_seeds": 2}}))
    result = StageResult(stage, tmp_path, reused=True, seconds=2.5)
    assert result.train_seconds() == 2.5  # nothing logged: the call's own time
    (tmp_path / "metrics.jsonl").write_text(json.dumps({"env_steps_per_s": 16.0}) + "\n")
    assert result.train_seconds() == 4.0
