"""HDDPG and HPPO as registered algorithms: a selecting manager over the env's pre-trained workers.

`make train ENV=orchard ALGO=hddpg` (or `hppo`) needs the env to declare its workers
(`hrljax.envs.base.Env.workers`, e.g. the orchard's W1–W4) and each worker to have been
trained already (`make train ENV=orchard_arm_reach ALGO=ddpg` …). `make_train` loads the
newest run of each worker under `workers_dir` (its first seed), wraps its greedy policy as a
`FrozenWorker` and builds `make_select`.
The pipeline `hrljax.pipelines.orchard` does both steps in order.
"""

from __future__ import annotations

import dataclasses
import functools
import sys
from collections.abc import Callable
from typing import Any

from hrljax.agents.common.trainer import Trainer
from hrljax.agents.ddpg.train import DDPGLearnerConfig
from hrljax.agents.hrl.select import HPPO_LEARNER, FrozenWorker, SelectConfig, make_select
from hrljax.agents.ppo.train import PPOLearnerConfig
from hrljax.agents.runs import first_instance, load_run
from hrljax.envs.base import Env
from hrljax.io.runs import find_runs, newest_checkpoint, run_progress


@dataclasses.dataclass(frozen=True)
class HDDPGConfig(SelectConfig):
    """HDDPG (the orchard study): a DDPG manager whose output range picks one of the env's pre-trained
    workers. Fields as `SelectConfig` (its `learner` a `DDPGLearnerConfig`), plus `workers_dir`."""

    learner: DDPGLearnerConfig = DDPGLearnerConfig()
    """The DDPG manager's learner (see `SelectConfig`)."""
    workers_dir: str = "runs"
    """Root of run directories holding the trained workers (`<workers_dir>/<worker env>/<algo>/*`)."""


@dataclasses.dataclass(frozen=True)
class HPPOConfig(SelectConfig):
    """HPPO (the orchard study): a PPO manager with a categorical over the env's pre-trained workers.
    Fields as `SelectConfig` (its `learner` a `PPOLearnerConfig`), plus `workers_dir`."""

    learner: PPOLearnerConfig = HPPO_LEARNER
    """The PPO manager's learner (see `SelectConfig`)."""
    workers_dir: str = "runs"
    """Root of run directories holding the trained workers (`<workers_dir>/<worker env>/<algo>/*`)."""


def load_workers(env: Env, workers_dir: str) -> tuple[FrozenWorker, ...]:
    """The env's declared workers as frozen greedy policies, from their newest finished runs (a
    run whose newest checkpoint is its last chunk; a newer run stopped half way is named on
    stderr and passed over).

    Raises:
      ValueError: the env declares no workers, or a worker has no finished run (the message
        names the worker env and the command that trains it, or resumes its unfinished run).
    """
    specs = env.unwrapped.workers
    if not specs:
        raise ValueError(f"env {env.name!r} declares no pre-trained workers (Env.workers); HDDPG/HPPO need them")
    workers = []
    for spec in specs:
        newest = {d.parent.name: d for d in find_runs(workers_dir, spec.env)}.get(spec.algo)
        try:
            run_dir = find_runs(workers_dir, spec.env, [spec.algo], finished=True)[0]
        except ValueError as err:
            if newest is None:
                raise ValueError(f"worker {spec.name!r} of {env.name!r}: {err}; train it first with "
                                 f"`make train ENV={spec.env} ALGO={spec.algo}`") from None
            done, total = run_progress(newest)
            raise ValueError(f"worker {spec.name!r} of {env.name!r}: {err}; its run {newest} stopped at chunk "
                             f"{done}/{total}: finish it with `python -m hrljax.train --env {spec.env} --algo {spec.algo} "
                             f"--resume {newest}` and the options in its config.json (the orchard pipeline "
                             f"resumes its own stages when run again)") from None
        if newest != run_dir:
            done, total = run_progress(newest)
            print(f"worker {spec.name!r}: passing over {newest}, stopped at chunk {done}/{total}; using {run_dir}",
                  file=sys.stderr)
        sizes, act, params = _frozen_policy(str(run_dir.resolve()), newest_checkpoint(run_dir))
        if sizes != (len(spec.obs_index), len(spec.action_index)):
            raise ValueError(f"worker {spec.name!r}: {spec.env} has observation/action sizes "
                             f"{sizes[0]}/{sizes[1]}, but {env.name!r} maps "
                             f"{len(spec.obs_index)}/{len(spec.action_index)} dims to it")
        workers.append(FrozenWorker(spec.name, lambda obs, act=act, params=params: act(params, obs),
                                    tuple(spec.obs_index), tuple(spec.action_index)))
    return tuple(workers)


@functools.lru_cache(maxsize=16)
def _frozen_policy(run_dir: str, checkpoint: tuple[str, int]) -> tuple[tuple[int, int], Callable, Any]:
    """`((obs size, action size), act, first seed's params)` of a trained worker run, loaded
    once per process and checkpoint: the orchard pipeline needs the same four workers six times
    (two trainings, three evaluations, the video), and each load traces the worker's init (~6 s). `checkpoint`
    (`newest_checkpoint`) is in the cache key: a resumed or retrained run
    loads again."""
    loaded = load_run(run_dir)
    sizes = (loaded.env.observation_size, loaded.env.action_size)
    return sizes, loaded.trainer.act, first_instance(loaded)


def make_train(config: HDDPGConfig | HPPOConfig, env: Env) -> Trainer:
    """The selector run over `env`'s pre-trained workers (see the module docstring)."""
    run = make_select(config, env, load_workers(env, config.workers_dir))
    return run.trainer
