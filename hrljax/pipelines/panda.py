"""`make train ENV=panda ALGO=hybrid`: the Panda study, from nothing to its tables and figures.

Stages, each an ordinary training run (`hrljax.runner.train`: progress bar, TensorBoard,
`metrics.jsonl`, checkpoints), `seeds` vmapped seeds each, skipped when finished and resumed
when cut short (`hrljax.pipelines.stages`):

1. the **monolithic** controller: DDPG on `panda_reach_avoid` (p_o = p_s = 4);
2. the hybrid's **sub-controllers**: DDPG on `panda_reach` (µ2) and on `panda_avoid` (µ1);
3. the **penalty sweep** (the thesis's Table 6.1): the monolithic controller retrained with each
   `(p_o, p_s)` of `penalties` (`penalty_seeds` seeds, under `<runs_dir>/panda_penalties`).

Then, with no more training, on `hrljax.envs.panda.evaluation_env` (the Panda study's
test, Algorithm 4: an episode ends with its success, so a collision after it does not count):

4. **random episodes** (`eval_episodes` per seed, the monolithic env's τ_o = 50 mm): success
   and collision rates of the monolithic and the hybrid controller (seed i's hybrid switches
   between seed i's sub-controllers), and of either sub-controller alone; the **τ_hyb sweep** of
   the hybrid; the penalty sweep's controllers;
5. the **5 fixed scenarios** (`hrljax.envs.panda.SCENARIOS`), monolithic against hybrid;
6. figures: training curves of the three controllers (return, success, collision), the average
   minimum distance per episode during training (the thesis's Figure 6.6), and a video of both
   controllers in the same scenario; `<out>/result.json` and `result.md` hold every number.

The Panda study's finding, checked plainly in `result.md`: the hybrid has a higher success rate, a
lower collision rate and is cheaper to train than the monolithic controller.

`--out` defaults to `runs/studies/panda`; `make reproduce STUDY=panda` writes the canonical
record, `benchmarks/panda/`, in place. One progress bar counts the stages; at the end the
tables are printed with the list of files written.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
import time

import jax
import jax.numpy as jnp
import tyro
from tqdm import tqdm

from hrljax.agents.ddpg import DDPGConfig
from hrljax.agents.runs import load_run
from hrljax.envs import train_defaults
from hrljax.io.cache import enable_compilation_cache
from hrljax.io.logging import code_fingerprint
from hrljax.pipelines import stages as stages_lib
from hrljax.pipelines.panda_eval import (
    Controllers,
    evaluate,
    evaluate_scenarios,
    rates,
    render_both,
    seed_params,
    summary,
)
from hrljax.pipelines.panda_report import check_claims, markdown, plot_training, read_metrics, steps_to
from hrljax.pipelines.stages import Stage, StageResult
from hrljax.pipelines.tasks import log_line


@dataclasses.dataclass(frozen=True)
class PipelineConfig:
    """Budgets and places of the Panda pipeline."""

    runs_dir: str = "runs"
    """Root of the run directories."""
    out: str = "runs/studies/panda"
    """Where `result.json`, `result.md`, the figures and the video go (`make reproduce
    STUDY=panda` gives `benchmarks/panda`, the canonical record)."""
    seeds: int = 5
    """Seeds of every controller (one vmapped program each)."""
    mono_steps: int = 400_000
    """Env steps per seed of the monolithic controller."""
    reach_steps: int = 150_000
    """Env steps per seed of the reaching sub-controller."""
    avoid_steps: int = 400_000
    """Env steps per seed of the avoiding sub-controller."""
    eval_episodes: int = 1000
    """Random evaluation episodes per seed. Measured: one monolithic run's 5 seeds collided in
    5.0 % of 100 episodes each and in 6.5 % of 1000 (`docs/studies/panda.md`), so 100
    leaves about ±1 % of evaluation noise on a rate near 5 %."""
    tau_hyb: float = 0.15
    """The hybrid's switching distance τ_hyb [m] for the main comparison."""
    tau_hyb_sweep: tuple[float, ...] = (0.07, 0.1, 0.15, 0.2, 0.3)
    """τ_hyb values of the sweep [m] (each must exceed the env's τ_o)."""
    penalties: tuple[str, ...] = ("4,4", "1,1", "10,10", "1,10", "10,1")
    """`p_o,p_s` pairs of the penalty sweep, each trained with the sweep's budget (the main run's
    4,4 is listed besides them with its own, larger budget); empty: no sweep."""
    penalty_seeds: int = 2
    """Seeds per penalty pair."""
    penalty_steps: int = 200_000
    """Env steps per seed of each penalty pair."""
    reward_margin: float = 0.0
    """`hrljax.envs.panda.PandaConfig.reward_margin` [m] of every stage whose reward has
    R_o (monolithic, avoid, the penalty sweep): the reward asks for `τ_o + reward_margin` of
    clearance while every evaluation counts collisions at τ_o. 0: the study's reward."""
    video: bool = True
    """Render both controllers in scenario 0."""
    fresh: bool = False
    """Retrain every stage even when a finished run exists."""
    progress: bool = True
    """The pipeline's progress bar."""

    def __post_init__(self):
        for name in ("seeds", "mono_steps", "reach_steps", "avoid_steps", "eval_episodes", "penalty_seeds",
                     "penalty_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}={getattr(self, name)!r}: expected an integer >= 1")
        for pair in self.penalties:
            _pair(pair)
        if not self.reward_margin >= 0:
            raise ValueError(f"reward_margin={self.reward_margin!r}: expected >= 0 [m]")


def _pair(text: str) -> tuple[float, float]:
    """`"1,10"` → `(1.0, 10.0)`; ValueError naming the bad entry."""
    try:
        p_o, p_s = (float(x) for x in text.split(","))
    except ValueError:
        raise ValueError(f"penalties entry {text!r}: expected 'p_o,p_s', e.g. '1,10'") from None
    return p_o, p_s


def ddpg_config(env: str, steps: int) -> DDPGConfig:
    """The DDPG settings registered for `env` (`hrljax.envs.train_defaults`, the same ones
    `make train ENV=<env> ALGO=ddpg` uses; see `hrljax.envs.panda`) for a budget of
    `steps` env steps; every stage's agent config is built here."""
    defaults = train_defaults(env, "ddpg")
    chunk = max(16, min(defaults["chunk_steps"], steps) // 16 * 16)
    return DDPGConfig(**dict(defaults, total_steps=steps, chunk_steps=chunk,
                             learning_starts=min(defaults["learning_starts"], steps // 4)))


MAIN_STAGES = ("monolithic", "reach", "avoid")
"""The stages of the main comparison, first in `stages`; the penalty sweep's follow them."""


def stages(cfg: PipelineConfig) -> list[Stage]:
    """Every training stage, in order: `monolithic`, `reach`, `avoid`, then one `penalty
    <p_o>,<p_s>` per pair of `cfg.penalties` (its `env_overrides` hold `p_o` and `p_s`), each
    under its own runs folder."""
    margin = {"reward_margin": cfg.reward_margin} if cfg.reward_margin > 0 else {}

    def stage(name, env, steps, env_overrides, seeds=cfg.seeds, runs_dir=cfg.runs_dir) -> Stage:
        return Stage(name, env, "ddpg", ddpg_config(env, steps), seeds=seeds, env_overrides=env_overrides,
                     runs_dir=runs_dir)

    out = [stage("monolithic", "panda_reach_avoid", cfg.mono_steps, margin),
           stage("reach", "panda_reach", cfg.reach_steps, {}),
           stage("avoid", "panda_avoid", cfg.avoid_steps, margin)]
    for pair in cfg.penalties:
        p_o, p_s = _pair(pair)
        out.append(stage(f"penalty {p_o:g},{p_s:g}", "panda_reach_avoid", cfg.penalty_steps,
                         {"p_o": p_o, "p_s": p_s, **margin}, seeds=cfg.penalty_seeds,
                         runs_dir=str(pathlib.Path(cfg.runs_dir) / "panda_penalties" / f"po{p_o:g}_ps{p_s:g}")))
    return out


def parse(argv=None) -> PipelineConfig:
    """The pipeline's settings from the command line (`argv`; default `sys.argv[1:]`)."""
    return tyro.cli(PipelineConfig, args=argv, description=__doc__.splitlines()[0])


def _train(cfg: PipelineConfig, todo: list[Stage], bar) -> tuple[dict[str, StageResult], dict]:
    """Every stage trained (or found finished): `({name: StageResult}, {name: training record})`."""
    done, training = {}, {}
    for stage in todo:
        bar.set_postfix_str(f"train {stage.name}")
        result = stages_lib.run_stage(stage, fresh=cfg.fresh, progress=False, log=log_line, tag="panda")
        done[stage.name] = result
        bar.update(1)
        rows = read_metrics(result.run_dir)
        training[stage.name] = {"steps": stage.agent.total_steps, "seeds": stage.seeds,
                                "wall_s": result.train_seconds(),
                                "steps_to_50": steps_to(rows, "episode_success", 0.5),
                                "final_success": rows[-1].get("episode_success"),
                                "final_collision": rows[-1].get("episode_collision")}
    return done, training


def _random_and_scenarios(cfg: PipelineConfig, ctrl: Controllers, key: jax.Array, bar) -> tuple[dict, dict]:
    """The random-episode rows of the monolithic and hybrid controllers and of either
    sub-controller alone, and the fixed scenarios' table of the monolithic and the hybrid."""
    p = ctrl.params
    policies = {"monolithic": (ctrl.flat("monolithic"), p["monolithic"]),
                "hybrid": (ctrl.hybrid(), (p["reach"], p["avoid"], _taus(cfg, cfg.tau_hyb))),
                "reach alone": (ctrl.flat("reach", slice(0, 17)), p["reach"]),
                "avoid alone": (ctrl.flat("avoid"), p["avoid"])}
    random_rows, scen_raw = {}, {}
    for name, (policy, params) in policies.items():
        bar.set_postfix_str(f"evaluate {name}")
        out, per_episode = evaluate(ctrl.env, policy, params, key, cfg.eval_episodes)
        random_rows[name] = summary(rates(out))
        random_rows[name]["wall_s_per_episode"] = {"mean": per_episode, "std": 0.0, "per_seed": []}
        if name in ("monolithic", "hybrid"):
            scen_raw[name] = evaluate_scenarios(ctrl.env, policy, params, key)
        bar.update(1)
    n_scen = scen_raw["monolithic"]["success"].shape[1]
    scenarios = {"per_scenario": [{n: summary({"success": scen_raw[n]["success"][:, i],
                                                  "collision": (scen_raw[n]["collision"][:, i] > 0).astype(float)})
                                   for n in scen_raw} for i in range(n_scen)],
                 "all": {n: summary({"success": scen_raw[n]["success"].mean(1),
                                      "collision": (scen_raw[n]["collision"] > 0).mean(1)}) for n in scen_raw}}
    return random_rows, scenarios


def _taus(cfg: PipelineConfig, tau: float) -> jax.Array:
    """float32 [seeds]: the hybrid's switching distance τ_hyb [m] for every seed."""
    return jnp.full((cfg.seeds,), tau, jnp.float32)


def _tau_sweep(cfg: PipelineConfig, ctrl: Controllers, key: jax.Array) -> dict:
    """`{τ_hyb: rates}` of the hybrid on random episodes; ValueError for a τ_hyb at or below τ_o."""
    tau_o = ctrl.env.unwrapped.config.tau_o
    sweep = {}
    for tau in cfg.tau_hyb_sweep:
        if not tau > tau_o:
            raise ValueError(f"tau_hyb_sweep value {tau!r} must exceed tau_o={tau_o!r}")
        params = (ctrl.params["reach"], ctrl.params["avoid"], _taus(cfg, tau))
        out, _ = evaluate(ctrl.env, ctrl.hybrid(), params, key, cfg.eval_episodes)
        sweep[f"{tau:g}"] = summary(rates(out))
    return sweep


def _penalty_rows(cfg: PipelineConfig, ctrl: Controllers, done: dict[str, StageResult], monolithic: dict,
                  key: jax.Array, bar) -> list[dict]:
    """The (p_o, p_s) sweep's rows: the main run's pair (`monolithic`, its random-episode row)
    with its own budget, then each penalty stage's controller on random episodes."""
    pc = ctrl.env.unwrapped.config
    rows = [dict(p_o=pc.p_o, p_s=pc.p_s, steps=cfg.mono_steps,
                 **{k: monolithic[k] for k in ("success", "collision", "return")})]
    for result in done.values():
        stage = result.stage
        if stage.name in MAIN_STAGES:
            continue
        bar.set_postfix_str(f"evaluate {stage.name}")
        loaded = load_run(result.run_dir)
        out, _ = evaluate(ctrl.env, lambda prm, s, k, act=loaded.trainer.act: act(prm, s.obs), seed_params(loaded),
                          key, cfg.eval_episodes)
        rows.append(dict(p_o=stage.env_overrides["p_o"], p_s=stage.env_overrides["p_s"], steps=stage.agent.total_steps,
                         **summary(rates(out))))
        bar.update(1)
    return rows


def _meta(cfg: PipelineConfig, env, done: dict[str, StageResult], wall_s: float, train_wall_s: float) -> dict:
    """`result.json`'s `meta`, less the curves and the video."""
    pc = env.unwrapped.config
    return {"seeds": cfg.seeds, "eval_episodes": cfg.eval_episodes, "episode_length": env.episode_length,
            "tau_o": pc.tau_o, "tau_s": pc.tau_s, "tau_hyb": cfg.tau_hyb, "cpus": os.cpu_count(),
            "code": code_fingerprint(), "reward_margin": cfg.reward_margin,
            "wall_s": wall_s, "train_wall_s": train_wall_s,
            "config": {**dataclasses.asdict(cfg), "out": stages_lib.relative(cfg.out),
                       "runs_dir": stages_lib.relative(cfg.runs_dir)},
            "runs": {k: stages_lib.relative(r.run_dir) for k, r in done.items()}}


def main(argv=None) -> int:
    cfg = parse(argv)
    enable_compilation_cache()
    made = stages_lib.provenance("hrljax.pipelines.panda", argv)
    t0 = time.perf_counter()
    todo = stages(cfg)
    # one bar: the trainings, the four controllers' evaluations, the sweep, the penalty rows, the video
    bar = tqdm(total=len(todo) + 4 + 1 + (len(todo) - len(MAIN_STAGES)) + int(cfg.video), unit="stage",
               desc="panda", disable=not cfg.progress, dynamic_ncols=True)
    done, training = _train(cfg, todo, bar)
    train_wall = time.perf_counter() - t0
    key = jax.random.PRNGKey(2021)
    ctrl = Controllers({k: done[k].run_dir for k in MAIN_STAGES})
    random_rows, scenarios = _random_and_scenarios(cfg, ctrl, key, bar)
    bar.set_postfix_str("τ_hyb sweep")
    sweep = _tau_sweep(cfg, ctrl, key)
    bar.update(1)
    penalties = _penalty_rows(cfg, ctrl, done, random_rows["monolithic"], key, bar)
    out_dir = pathlib.Path(cfg.out)
    curves = plot_training({k: r.run_dir for k, r in done.items()}, out_dir / "training.png")
    meta = {**_meta(cfg, ctrl.env, done, time.perf_counter() - t0, train_wall), "curves": curves.name, "video": None}
    res = {"provenance": made, "meta": meta, "random": random_rows, "scenarios": scenarios, "tau_hyb_sweep": sweep,
           "penalties": penalties, "training": training}
    res["claims"] = check_claims(res)
    out_dir.mkdir(parents=True, exist_ok=True)
    _write(out_dir, res)  # the numbers are safe before the video is rendered
    if cfg.video:
        bar.set_postfix_str("video")
        video = render_both(ctrl, out_dir, cfg.tau_hyb, log_line)
        res["meta"]["video"] = None if video is None else pathlib.Path(video).name
        _write(out_dir, res)
        bar.update(1)
    bar.close()
    print(markdown(res))
    print(stages_lib.written(out_dir, stages_lib.relative(cfg.runs_dir)))
    return 0


def _write(out_dir: pathlib.Path, res: dict) -> None:
    """`result.json` and `result.md` of `res`."""
    (out_dir / "result.json").write_text(json.dumps(res, indent=1) + "\n")
    (out_dir / "result.md").write_text(markdown(res))


if __name__ == "__main__":
    raise SystemExit(main())
