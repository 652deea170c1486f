"""`make train ENV=orchard`: the orchard study's whole pipeline, from nothing to a comparison table.

Stages, each an ordinary training run (`hrljax.runner.train`: progress bar, TensorBoard,
`metrics.jsonl`, checkpoints) under `<runs_dir>/<env>/<algo>/`:

1. the four workers W1–W4, DDPG each on its own env (`orchard_arm_reach`, `orchard_arm_avoid`,
   `orchard_base_reach`, `orchard_base_avoid`), one seed each — they are frozen parts;
2. HDDPG and HPPO: a DDPG / PPO manager choosing among the frozen workers every step on the full
   task (`hrljax.agents.hrl.pretrained`), `seeds` seeds in one vmapped program;
3. the flat baselines: DDPG and PPO on the full task with its combined reward, `seeds` seeds;
4. evaluation of the four, of `harvest_rule` switching the
   same frozen workers (the reference: what the workers allow a manager that knows the task)
   and of a uniform random policy: `eval_episodes` greedy episodes per
   seed; the metrics of `hrljax.envs.orchard.orchard` summed per episode, then mean ± std
   over seeds, written to `<out>/result.json` and `result.md`, and a video of one HDDPG
   episode (`<out>/hddpg.mp4`, GIF without imageio-ffmpeg, or a clear message when no GL is
   available) and the training curves (`<out>/curves.png`).

Stages run two at a time (`--jobs`), each in a process of its own, as their inputs allow: the
four workers, then the two managers and the flat baselines; each evaluation once its training
has finished, and the video once HDDPG's has (`tasks`,
`hrljax.pipelines.tasks.run_tasks`). Nothing is lost on a crash: a stage whose run
finished is skipped, one that stopped part-way is resumed from its newest checkpoint (`--fresh`
retrains everything). A killed pipeline, even by SIGKILL, takes its child processes with it:
each training child saves its chunk and exits (`hrljax.pipelines.tasks.run_tasks`), so
none trains on beside the rerun. A finished evaluation is not repeated either: its row is kept under
`<runs_dir>/orchard/_evaluations/` with the runs, settings and code it came from, and read back
while they are unchanged (`--reevaluate` evaluates again). The default budget is sized to finish on
2 CPU cores in about 30 minutes (`result.json` records the time).

`--out` defaults to `runs/studies/orchard`; `make reproduce STUDY=orchard` writes the
canonical record, `benchmarks/orchard/`, in place. One progress bar counts the stages; at the
end the table is printed with the list of files written.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
import time

import jax
import tyro

import hrljax
from hrljax.agents.ddpg import DDPGLearnerConfig
from hrljax.agents.hrl.pretrained import load_workers
from hrljax.agents.hrl.select import HPPO_LEARNER, ensemble_worker, rule_manager
from hrljax.agents.registry import agent
from hrljax.agents.runs import load_run, seed_policy, without_buffers
from hrljax.envs.orchard import OrchardConfig, OrchardEnv, harvest_rule
from hrljax.envs.overrides import parse_overrides
from hrljax.eval.episodes import episode_metrics, seeds_episode_metrics
from hrljax.io.cache import enable_compilation_cache
from hrljax.io.logging import code_fingerprint
from hrljax.io.runs import find_runs, newest_checkpoint
from hrljax.pipelines import stages as stages_lib
from hrljax.pipelines.orchard_report import check_claims, markdown, plot_curves, summarise
from hrljax.pipelines.stages import Stage, StageResult
from hrljax.pipelines.tasks import Task, log_line, run_tasks
from hrljax.video import NoGL, default_suffix, policy_of, record_episode, render


@dataclasses.dataclass(frozen=True)
class PipelineConfig:
    """Budgets and places of the orchard pipeline."""

    runs_dir: str = "runs"
    """Root of the run directories (workers, managers, baselines)."""
    out: str = "runs/studies/orchard"
    """Where `result.json`, `result.md`, the curves and the video go (`make reproduce
    STUDY=orchard` gives `benchmarks/orchard`, the canonical record)."""
    seeds: int = 5
    """Seeds of each manager and baseline (one vmapped program each)."""
    worker_steps: int = 60_000
    """Env steps per worker run."""
    manager_steps: int = 300_000
    """Env steps per seed of HDDPG and HPPO (scratch runs of HDDPG over one set of workers picked
    0.9 apples per episode after 60k steps, 3.0 after 180k, 3.1–3.6 after 300k)."""
    flat_steps: int = 120_000
    """Env steps per seed of the flat DDPG and PPO: fewer than the managers', to keep the whole
    pipeline within 30 minutes on 2 cores (so the managers also have the workers' training
    behind them; `result.md` says so)."""
    eval_episodes: int = 20
    """Greedy evaluation episodes per seed."""
    episode_length: int = 600
    """Time limit of the full task [steps] (the env's default), for every stage and row on it."""
    video: bool = True
    """Render one HDDPG episode."""
    fresh: bool = False
    """Retrain every stage even when a finished run exists (and so evaluate every row again)."""
    reevaluate: bool = False
    """Evaluate every row again even when `<runs_dir>/orchard/_evaluations/` holds its result
    for the same runs, settings and code (an edited file of hrljax or envs_xml already makes
    every row count as new: `hrljax.io.logging.code_fingerprint`)."""
    progress: bool = True
    """The pipeline's progress bar."""
    env_set: tuple[str, ...] = ()
    """Overrides of the full task's env config as `KEY=VALUE` (`touch_penalty=3 observe_humans=true`,
    `OrchardConfig` fields) for the managers, the flat baselines and the
    rule and random rows; the workers' envs keep their defaults. Give a separate `--out` and
    `--runs-dir`: the committed table is the defaults'."""
    jobs: int = 2
    """Stages (trainings, evaluations) run side by side, each in a process of its own, as their
    inputs allow (`hrljax.pipelines.tasks.run_tasks`); 1 runs them one after another in
    this process."""

    def __post_init__(self):
        for name in ("seeds", "worker_steps", "manager_steps", "flat_steps", "eval_episodes", "episode_length", "jobs"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}={getattr(self, name)!r}: expected an integer >= 1")
        try:
            given = parse_overrides(self.env_set)
        except ValueError as err:
            raise ValueError(f"env_set={self.env_set!r}: {err}") from None
        if "episode_length" in given:
            raise ValueError(f"env_set={self.env_set!r}: set the time limit with episode_length, not env_set")


def full_task_overrides(cfg: PipelineConfig) -> dict:
    """The env overrides of every stage and row on the full task: `episode_length` when it is
    not the env's default, then `env_set`."""
    length = {} if cfg.episode_length == OrchardConfig().episode_length else {"episode_length": cfg.episode_length}
    return {**length, **parse_overrides(cfg.env_set)}


def agent_config(algo: str, **fields):
    """The agent config of `algo` (its class in `hrljax.agents.registry`) with `fields`; every
    stage's config is built here."""
    return agent(algo)[0](**fields)


def _off_policy(steps: int, chunk: int, starts: int, **over) -> dict:
    """The DDPG settings every orchard stage shares: 16 envs, 4 updates per vectorised step,
    128×128 networks (measured: W1 touches its apple in ~26 steps after 40k env steps)."""
    return dict(num_envs=16, total_steps=steps, chunk_steps=chunk, learning_starts=starts, batch_size=128,
                actor_hidden=(128, 128), critic_hidden=(128, 128), buffer_size=200_000, **over)


def _chunk_of(steps: int, per: int) -> int:
    """Env steps per chunk: at most 4000, a multiple of `per` (the parallel envs)."""
    return max(per, min(4_000, steps) // per * per)


def stages(cfg: PipelineConfig) -> list[Stage]:
    """Every training stage, in order: the four workers, HDDPG, HPPO, flat DDPG and PPO. A stage
    is named `<env>/<algo>`; those on the full task get `full_task_overrides`."""
    def stage(env, algo, seeds, **fields) -> Stage:
        overrides = full_task_overrides(cfg) if env == "orchard" else {}
        return Stage(f"{env}/{algo}", env, algo, agent_config(algo, **fields), seeds=seeds, env_overrides=overrides,
                     runs_dir=cfg.runs_dir)

    w, m, f = cfg.worker_steps, cfg.manager_steps, cfg.flat_steps
    out = [stage(spec.env, "ddpg", 1, **_off_policy(w, _chunk_of(w, 16), min(4_000, w // 4), updates_per_step=4))
           for spec in OrchardEnv("orchard").workers]
    # the workers' folder saved absolute, so the run loads them from any working directory
    select = dict(num_envs=16, total_steps=m, chunk_steps=_chunk_of(m, 16),
                  workers_dir=str(pathlib.Path(cfg.runs_dir).resolve()))
    out.append(stage("orchard", "hddpg", cfg.seeds, **select, learner=DDPGLearnerConfig(
        learning_starts=min(4_000, m // 4), batch_size=128, actor_hidden=(128, 128), critic_hidden=(128, 128),
        buffer_size=200_000, updates_per_step=2)))
    out.append(stage("orchard", "hppo", cfg.seeds, **select,
                     learner=dataclasses.replace(HPPO_LEARNER, num_steps=64, num_minibatches=4)))
    out.append(stage("orchard", "ddpg", cfg.seeds, **_off_policy(f, _chunk_of(f, 16), min(4_000, f // 4),
                                                                 updates_per_step=4)))
    ppo_chunk = 16 * 128
    out.append(stage("orchard", "ppo", cfg.seeds, num_envs=16, num_steps=128, total_steps=max(f, ppo_chunk),
                     chunk_steps=ppo_chunk, num_minibatches=8))
    return out


def run_stage(cfg: PipelineConfig, stage: Stage, log=print) -> StageResult:
    """Trains one stage, or resumes / skips it (`hrljax.pipelines.stages.run_stage`)."""
    return stages_lib.run_stage(stage, fresh=cfg.fresh, progress=cfg.progress, log=log, tag="orchard")


def run_episodes(loaded, episodes: int, env=None):
    """The jitted evaluation of a loaded run's seeds: `(state, key) -> metrics [seeds, episodes]`,
    its greedy policy on `episodes` episodes per seed, in `env` (default: the run's own; another
    must take the same observation). `state` is any state of the run's structure with its buffers
    cut (`without_buffers`), so one compiled program serves every checkpoint
    of the run (the checkpoint-by-checkpoint evaluation of `docs/studies/orchard.md`)."""
    policy, env = seed_policy(loaded), loaded.env if env is None else env
    return jax.jit(lambda st, k: seeds_episode_metrics(env, policy, st, k, episodes))


def policy_episodes(env, policy, episodes: int):
    """The jitted evaluation of a fixed `policy(obs, key) -> action`: `keys [seeds] -> metrics
    [seeds, episodes]`, one group of `episodes` per key."""
    return jax.jit(jax.vmap(lambda k: episode_metrics(env, policy, k, episodes)))


def evaluate_run(run_dir: pathlib.Path, episodes: int, key: jax.Array) -> dict:
    """Per-seed means of the episode metrics of a trained run (greedy policy)."""
    loaded = load_run(run_dir)
    out, wall = stages_lib.timed(run_episodes(loaded, episodes), without_buffers(loaded.state, batch_dims=1), key)
    return summarise(out, wall / (loaded.instances * episodes))


def evaluate_policy(env, policy, seeds: int, episodes: int, key: jax.Array) -> dict:
    """The same metrics for a fixed `policy(obs, key) -> action` (`seeds` groups of `episodes`)."""
    out, wall = stages_lib.timed(policy_episodes(env, policy, episodes), jax.random.split(key, seeds))
    return summarise(out, wall / (seeds * episodes))


def random_policy(env):
    """`policy(obs, key)`: a uniform random action in the env's box."""
    low, high = env.action_bounds.low, env.action_bounds.high
    return lambda obs, k: jax.random.uniform(k, (env.action_size,), minval=low, maxval=high)


def rule_policy(env, workers_dir: str, rule=None):
    """`policy(obs, key)`: `rule(obs) -> worker index` (default
    `harvest_rule`) switching the env's frozen workers, loaded
    from their newest runs under `workers_dir`."""
    worker = ensemble_worker(load_workers(env, workers_dir), env)
    manager = rule_manager(harvest_rule if rule is None else rule)
    return lambda obs, k: worker.env_action(worker.act((), obs, manager.act((), obs, k)))


EVAL_KEY = 12345
"""Seed of the evaluation key: every agent meets the same episodes."""


def _train(cfg: PipelineConfig, stage: Stage) -> StageResult:
    """One training stage (a `Task`)."""
    return run_stage(cfg, stage, log=log_line)


def _row_inputs(cfg: PipelineConfig, name: str, run_dir: str | None) -> dict:
    """Everything the table row `name` depends on (`kept_result`):
    the settings, the trained run by its newest checkpoint, and, for the rows that act through
    the frozen workers (HDDPG, HPPO, the rule), the four worker runs."""

    def run_id(path) -> dict:
        path = pathlib.Path(path).resolve()
        return {"dir": str(path), "checkpoint": list(newest_checkpoint(path))}

    inputs = {"row": name, "eval_episodes": cfg.eval_episodes, "eval_key": EVAL_KEY,
              "env_overrides": full_task_overrides(cfg),
              "seeds": cfg.seeds if run_dir is None else None,  # a run evaluates the seeds it trained
              "run": None if run_dir is None else run_id(run_dir)}
    if name in ("hddpg", "hppo", "rule"):
        inputs["workers"] = [run_id(find_runs(cfg.runs_dir, spec.env, [spec.algo], finished=True)[0])
                             for spec in hrljax.make("orchard").unwrapped.workers]
    return inputs


def _evaluate(cfg: PipelineConfig, name: str, run_dir: str | None) -> dict:
    """The table row of `name`: a trained run's, or the rule's or random policy's; read back from
    `<runs_dir>/orchard/_evaluations/<name>.json` when nothing it depends on changed
    (`_row_inputs`), so running the pipeline again costs no evaluation."""

    def compute() -> dict:
        key = jax.random.PRNGKey(EVAL_KEY)
        if run_dir is not None:
            return evaluate_run(pathlib.Path(run_dir), cfg.eval_episodes, key)
        full = hrljax.make("orchard", **full_task_overrides(cfg))
        policy = rule_policy(full, cfg.runs_dir) if name == "rule" else random_policy(full)
        return evaluate_policy(full, policy, cfg.seeds, cfg.eval_episodes, key)

    path = pathlib.Path(cfg.runs_dir) / "orchard" / "_evaluations" / f"{name}.json"
    return stages_lib.kept_result(path, _row_inputs(cfg, name, run_dir), compute, fresh=cfg.fresh or cfg.reevaluate,
                                  log=log_line, tag="orchard")


def _trained_run(cfg: PipelineConfig, env: str, algo: str) -> str:
    """The finished run of the training stage `<env>/<algo>` (`stages`), for the tasks that
    come after it."""
    for stage in stages(cfg):
        if (stage.env, stage.algo) == (env, algo):
            found = stages_lib.stage_run(stage)
            if found is None or not found.finished:
                raise RuntimeError(f"{env}/{algo}: no finished run of this stage under {cfg.runs_dir} "
                                   f"(found {found})")
            return str(found.run_dir)
    raise ValueError(f"{env}/{algo}: not a training stage of the pipeline")


def _evaluate_row(cfg: PipelineConfig, name: str) -> dict:
    """`_evaluate` of a trained agent (its stage's finished run) or of `rule`/`random`."""
    return _evaluate(cfg, name, None if name in ("rule", "random") else _trained_run(cfg, "orchard", name))


def _video(cfg: PipelineConfig) -> str | None:
    """One HDDPG episode rendered into `<out>` (None, with the reason logged, without GL)."""

    loaded = load_run(_trained_run(cfg, "orchard", "hddpg"))
    episode = record_episode(loaded.env, policy_of(loaded), jax.random.PRNGKey(EVAL_KEY))
    try:
        video = str(render(loaded.env, episode, pathlib.Path(cfg.out) / f"hddpg{default_suffix()}",
                           camera="overview"))
        log_line(f"[orchard] video: {video}")
        return video
    except NoGL as err:
        log_line(f"[orchard] no video: {err}")
        return None


ROWS = ("hddpg", "hppo", "ddpg", "ppo", "rule", "random")
"""The rows of the comparison table, in its order."""


def tasks(cfg: PipelineConfig) -> list[Task]:
    """Every training, evaluation and the video as `Task` s: the
    managers after the four workers; each evaluation after its training (the rule's after the
    workers', the random policy's at once); the video after HDDPG's training."""
    child = dataclasses.replace(cfg, progress=False)  # the pipeline's bar is the only one
    out, workers = [], []
    for stage in stages(cfg):
        name = f"train {stage.name}"
        managers = stage.env == "orchard" and stage.algo in ("hddpg", "hppo")
        out.append(Task(name, _train, (child, stage), tuple(workers) if managers else ()))
        if stage.env != "orchard":
            workers.append(name)
    after = {"rule": tuple(workers), "random": ()}
    out += [Task(f"evaluate {row}", _evaluate_row, (child, row), after.get(row, (f"train orchard/{row}",)))
            for row in ROWS]
    if cfg.video:
        out.append(Task("video", _video, (child,), ("train orchard/hddpg",)))
    return out


def parse(argv=None) -> PipelineConfig:
    """The pipeline's settings from the command line (`argv`; default `sys.argv[1:]`)."""
    return tyro.cli(PipelineConfig, args=argv, description=__doc__.splitlines()[0])


def _meta(cfg: PipelineConfig, trained: list[StageResult], phase_s: dict, wall_s: float) -> dict:
    """`result.json`'s `meta`, less the video, the curves and the claims."""
    return {"seeds": cfg.seeds, "eval_episodes": cfg.eval_episodes, "episode_length": cfg.episode_length,
            "wall_s": wall_s, "phase_s": phase_s, "cpus": os.cpu_count(), "code": code_fingerprint(),
            "config": {**dataclasses.asdict(cfg), "out": stages_lib.relative(cfg.out),
                       "runs_dir": stages_lib.relative(cfg.runs_dir)},
            "runs": {r.stage.name: stages_lib.relative(r.run_dir) for r in trained}}


def main(argv=None) -> int:
    cfg = parse(argv)
    enable_compilation_cache()
    made = stages_lib.provenance("hrljax.pipelines.orchard", argv)
    t0 = time.perf_counter()
    done, phase_s = run_tasks(tasks(cfg), cfg.jobs, log=log_line, progress=cfg.progress, desc="orchard")
    trained = [r for r in done.values() if isinstance(r, StageResult)]
    results = {row: done[f"evaluate {row}"] for row in ROWS}
    video = done.get("video")
    out = pathlib.Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    curves = plot_curves({(r.stage.env, r.stage.algo): r.run_dir for r in trained}, out / "curves.png")
    meta = {**_meta(cfg, trained, phase_s, time.perf_counter() - t0),
            "video": None if video is None else pathlib.Path(video).name, "curves": curves.name}
    meta["claims"] = check_claims(results)
    (out / "result.json").write_text(json.dumps({"provenance": made, "meta": meta, "results": results},
                                                indent=1) + "\n")
    (out / "result.md").write_text(markdown(results, meta))
    print(markdown(results, meta))
    print(stages_lib.written(out, stages_lib.relative(cfg.runs_dir)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
