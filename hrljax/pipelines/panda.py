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
import math
import os
import pathlib
import time

import jax
import jax.numpy as jnp
import numpy as np
import tyro

from hrljax.io.logging import code_fingerprint
from hrljax.pipelines import stages as stages_lib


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


def ddpg_config(env: str, steps: int):
    """The DDPG settings registered for `env` (`hrljax.envs.train_defaults`, the same ones
    `make train ENV=<env> ALGO=ddpg` uses; see `hrljax.envs.panda`) for a budget of
    `steps` env steps."""
    from hrljax.agents.ddpg import DDPGConfig
    from hrljax.envs import train_defaults

    defaults = train_defaults(env, "ddpg")
    chunk = max(16, min(defaults["chunk_steps"], steps) // 16 * 16)
    return DDPGConfig(**dict(defaults, total_steps=steps, chunk_steps=chunk,
                             learning_starts=min(defaults["learning_starts"], steps // 4)))


def stages(cfg: PipelineConfig) -> list[dict]:
    """Every training stage, in order: `name`, `env`, `seeds`, `config`, `runs_dir`,
    `env_overrides`; a penalty-sweep stage also `penalty`, its `(p_o, p_s)`."""
    margin = (f"reward_margin={cfg.reward_margin:g}",) if cfg.reward_margin > 0 else ()

    def stage(name, env, steps, env_overrides, seeds=cfg.seeds, runs_dir=cfg.runs_dir, **extra):
        return dict(name=name, env=env, seeds=seeds, config=ddpg_config(env, steps), runs_dir=runs_dir,
                    env_overrides=env_overrides, **extra)

    out = [stage("monolithic", "panda_reach_avoid", cfg.mono_steps, env_overrides=margin),
           stage("reach", "panda_reach", cfg.reach_steps, env_overrides=()),
           stage("avoid", "panda_avoid", cfg.avoid_steps, env_overrides=margin)]
    for pair in cfg.penalties:
        p_o, p_s = _pair(pair)
        out.append(stage(f"penalty {p_o:g},{p_s:g}", "panda_reach_avoid", cfg.penalty_steps,
                         seeds=cfg.penalty_seeds,
                         runs_dir=str(pathlib.Path(cfg.runs_dir) / "panda_penalties" / f"po{p_o:g}_ps{p_s:g}"),
                         env_overrides=(f"p_o={p_o:g}", f"p_s={p_s:g}") + margin, penalty=(p_o, p_s)))
    return out


# -- evaluation ------------------------------------------------------------------------------

def _seed_params(loaded) -> object:
    """The run's training state per seed without replay buffers ([seeds, ...] leaves)."""
    from hrljax.agents.runs import without_buffers

    return without_buffers(loaded.state, batch_dims=1)


def _rates(out: dict) -> dict:
    """Per-seed success rate, collision rate, mean return and mean minimum distance from the
    episode sums `out` (each [seeds, episodes])."""
    return {"success": out["success"].mean(-1), "collision": out["collision"].mean(-1),
            "return": out["return"].mean(-1), "d_min_avg": (out["d_min"] / out["length"]).mean(-1),
            "table": (out["table"] > 0).mean(-1)}


def _summary(per_seed: dict) -> dict:
    return {k: {"mean": float(np.mean(v)), "std": float(np.std(v)), "per_seed": [float(x) for x in np.ravel(v)]}
            for k, v in per_seed.items()}


class Controllers:
    """The trained controllers of a pipeline run, as per-seed jittable policies on
    `panda_reach_avoid`; `env` is the monolithic run's env as the Panda study tests on it
    (`hrljax.envs.panda.evaluation_env`)."""

    def __init__(self, dirs: dict):
        from hrljax.agents.runs import load_run

        self.loaded = {name: load_run(d) for name, d in dirs.items()}
        from hrljax.envs.panda import evaluation_env

        self.env = evaluation_env(self.loaded["monolithic"].env)
        self.params = {name: _seed_params(run) for name, run in self.loaded.items()}

    def flat(self, name: str, obs_slice: slice = slice(None)):
        """`policy(params_i, state, key)` of a DDPG run acting on (a slice of) the 20-state."""
        act = self.loaded[name].trainer.act

        def policy(params, state, key):
            return act(params, state.obs[obs_slice])

        return policy

    def hybrid(self):
        """`policy((reach_i, avoid_i, tau_hyb), state, key)`: Algorithm 2 over seed i's pair."""
        from hrljax.agents.hrl.hybrid import hybrid_action
        from hrljax.agents.hrl.select import FrozenWorker

        cfg = self.env.unwrapped.config
        reach_act, avoid_act = self.loaded["reach"].trainer.act, self.loaded["avoid"].trainer.act

        def policy(params, state, key):
            reach_p, avoid_p, tau = params
            reach = FrozenWorker("reach", lambda o: reach_act(reach_p, o), tuple(range(17)), tuple(range(7)))
            avoid = FrozenWorker("avoid", lambda o: avoid_act(avoid_p, o), tuple(range(20)), tuple(range(7)))
            action, _ = hybrid_action(state.obs, state.info["d_min"], state.info["d_target"], reach, avoid,
                                      cfg.tau_o, cfg.tau_s, tau)
            return action

        return policy


def evaluate(env, policy, params, key: jax.Array, episodes: int, env_params=None) -> tuple[dict, float]:
    """Episode sums for every seed: `policy(params_i, state, key)` with `params` stacked
    [seeds, ...]; returns `(dict of [seeds, episodes], seconds per episode)`."""
    from hrljax.eval.episodes import seeds_episode_metrics

    seeds = int(jax.tree.leaves(params)[0].shape[0])
    run = jax.jit(lambda p, k: seeds_episode_metrics(env, policy, p, k, episodes, params=env_params, on_state=True))
    out, wall = stages_lib.timed(run, params, key)
    return out, wall / (seeds * episodes)


def evaluate_scenarios(env, policy, params, key: jax.Array) -> dict:
    """Each fixed scenario once per seed: success and collision [seeds, scenarios]."""
    from hrljax.envs.panda import SCENARIOS, scenario_params
    from hrljax.eval.episodes import episode_metrics

    scen = jax.tree.map(lambda *x: jnp.stack(x), *[scenario_params(i) for i in range(len(SCENARIOS))])

    def per_seed(p, k):
        one = lambda sp: episode_metrics(env, lambda s, k2: policy(p, s, k2), k, 1, params=sp, on_state=True)  # noqa: E731
        return jax.tree.map(lambda x: x[:, 0], jax.vmap(one)(scen))

    seeds = int(jax.tree.leaves(params)[0].shape[0])
    out, _ = stages_lib.timed(jax.jit(jax.vmap(per_seed)), params, jax.random.split(key, seeds))
    return out


def steps_to(rows: list[dict], key: str, level: float) -> float:
    """First logged env step at which `rows[key]` reached `level` (NaN: never)."""
    for r in rows:
        v = r.get(key)
        if v is not None and math.isfinite(v) and v >= level:
            return float(r["steps"])
    return math.nan


def read_metrics(run_dir) -> list[dict]:
    """The rows of a run's `metrics.jsonl`."""
    return [json.loads(line) for line in (pathlib.Path(run_dir) / "metrics.jsonl").read_text().splitlines()]


def plot_training(dirs: dict, path: pathlib.Path) -> pathlib.Path:
    """Training curves (return, success, collision per episode; mean over seeds) of the three
    controllers, and their average minimum distance per episode (Figure 6.6)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hrljax.eval.plots import save_figure

    fig, axes = plt.subplots(1, 4, figsize=(16, 3.6))
    for name in ("monolithic", "reach", "avoid"):
        rows = [r for r in read_metrics(dirs[name]) if r.get("episode_return") is not None
                and math.isfinite(r["episode_return"])]
        steps = [r["steps"] for r in rows]
        axes[0].plot(steps, [r["episode_return"] for r in rows], label=name)
        axes[1].plot(steps, [r["episode_success"] for r in rows], label=name)
        axes[2].plot(steps, [r["episode_collision"] for r in rows], label=name)
        axes[3].plot(steps, [r["episode_d_min"] / r["episode_length"] for r in rows], label=name)
    titles = ("episode return", "success rate (30 steps at the target)", "collision rate (d_min < τ_o)",
              "average minimum distance per episode [m]")
    for ax, title in zip(axes, titles):
        ax.set(title=title, xlabel="env steps per seed")
        ax.legend(fontsize=7)
    return save_figure(fig, path)


def markdown(res: dict) -> str:
    """The tables of `result.md`."""
    meta = res["meta"]

    def cell(row, k, pct=True):
        m, s = row[k]["mean"], row[k]["std"]
        return f"{100 * m:.1f} ± {100 * s:.1f} %" if pct else f"{m:.3f} ± {s:.3f}"

    lines = ["# Panda reach with a moving obstacle: monolithic DDPG against the hybrid controller", "",
             f"{meta['seeds']} seeds; τ_o = {meta['tau_o'] * 1000:.0f} mm, τ_s = {meta['tau_s'] * 1000:.0f} mm, "
             + (f"trained with a reward margin of {meta['reward_margin'] * 1000:.0f} mm (R_o below "
                f"{(meta['tau_o'] + meta['reward_margin']) * 1000:.0f} mm; collisions counted at τ_o), "
                if meta.get("reward_margin") else "") +
             f"τ_hyb = {meta['tau_hyb'] * 1000:.0f} mm; {meta['eval_episodes']} random episodes of up to "
             f"{meta['episode_length']} steps per seed, each ending with its success (the Panda study's test, Algorithm 4); "
             "mean ± std over seeds. This invocation of the "
             f"pipeline took {meta['wall_s']:.0f} s on {meta['cpus']} CPU cores"
             + (f" ({meta['code']['cpu']}), " if "code" in meta else ", ") +
             f"{meta.get('train_wall_s', meta['wall_s']):.0f} s of it in training stages (finished stages are "
             "reused, so a rerun only evaluates; each controller's own training time is in the training table).", "",
             "## Random episodes", "", "| controller | success | collision | return | avg d_min [m] |",
             "|---|---|---|---|---|"]
    for name, row in res["random"].items():
        lines.append(f"| {name} | {cell(row, 'success')} | {cell(row, 'collision')} | "
                     f"{row['return']['mean']:.1f} ± {row['return']['std']:.1f} | {cell(row, 'd_min_avg', False)} |")
    lines += ["", "## The 5 fixed scenarios (obstacle crossing the path to the target)", "",
              "| scenario | monolithic success | monolithic collision | hybrid success | hybrid collision |",
              "|---|---|---|---|---|"]
    for i, row in enumerate(res["scenarios"]["per_scenario"]):
        lines.append(f"| {i} | {cell(row['monolithic'], 'success')} | {cell(row['monolithic'], 'collision')} | "
                     f"{cell(row['hybrid'], 'success')} | {cell(row['hybrid'], 'collision')} |")
    tot = res["scenarios"]["all"]
    lines.append(f"| all | {cell(tot['monolithic'], 'success')} | {cell(tot['monolithic'], 'collision')} | "
                 f"{cell(tot['hybrid'], 'success')} | {cell(tot['hybrid'], 'collision')} |")
    lines += ["", "## τ_hyb sweep (hybrid, random episodes)", "", "| τ_hyb [mm] | success | collision |",
              "|---|---|---|"]
    for tau, row in res["tau_hyb_sweep"].items():
        lines.append(f"| {float(tau) * 1000:.0f} | {cell(row, 'success')} | {cell(row, 'collision')} |")
    if res.get("penalties"):
        lines += ["", "## (p_o, p_s) sweep (monolithic, random episodes; like the thesis's Table 6.1)", "",
                  "| p_o | p_s | env steps per seed | seeds | success | collision |", "|---|---|---|---|---|---|"]
        for row in res["penalties"]:
            lines.append(f"| {row['p_o']:g} | {row['p_s']:g} | {row['steps']:,} | {len(row['success']['per_seed'])} | "
                         f"{cell(row, 'success')} | {cell(row, 'collision')} |")
    lines += ["", "## Training cost", "", "| controller | env steps per seed | wall-clock [s] | "
              "steps to 50 % training success |", "|---|---|---|---|"]
    for name, row in res["training"].items():
        reached = "never" if not math.isfinite(row["steps_to_50"]) else f"{row['steps_to_50']:,.0f}"
        lines.append(f"| {name} | {row['steps']:,} | {row['wall_s']:.0f} | {reached} |")
    lines += ["", "## The Panda study's finding", ""]
    for c in res["claims"]:
        lines.append(f"- {c['claim']}: **{'holds' if c['holds'] else 'does not hold'}** ({c['detail']})")
    return "\n".join(lines) + "\n"


def check_claims(res: dict) -> list[dict]:
    """The Panda study's claim: the hybrid has higher success, lower collision and cheaper training. A rate claim
    holds when the hybrid's mean over seeds is on the claimed side; its detail also says whether
    the gap exceeds two standard errors of the difference over the seeds (`clear`)."""
    out = []
    for where, rows in (("random episodes", res["random"]), ("fixed scenarios", res["scenarios"]["all"])):
        mono, hyb = rows["monolithic"], rows["hybrid"]
        for key, verb, better in (("success", "succeeds more often", 1.0), ("collision", "collides less often", -1.0)):
            gap = better * (hyb[key]["mean"] - mono[key]["mean"])
            n = max(len(hyb[key]["per_seed"]), 2)
            se = math.sqrt((hyb[key]["std"] ** 2 + mono[key]["std"] ** 2) / (n - 1))
            clear = abs(gap) > 2 * se
            out.append({"claim": f"hybrid {verb} ({where})", "holds": gap > 0, "clear": clear,
                        "detail": f"{100 * hyb[key]['mean']:.1f} % vs {100 * mono[key]['mean']:.1f} %; the gap is "
                                  f"{'more' if clear else 'less'} than 2 standard errors over the seeds"})
    t = res["training"]
    hybrid_wall = t["reach"]["wall_s"] + t["avoid"]["wall_s"]
    out.append({"claim": "hybrid is cheaper to train (both sub-controllers against the monolithic)",
                "holds": hybrid_wall < t["monolithic"]["wall_s"],
                "detail": f"{hybrid_wall:.0f} s vs {t['monolithic']['wall_s']:.0f} s of training"})
    return out


def parse(argv=None) -> PipelineConfig:
    """The pipeline's settings from the command line (`argv`; default `sys.argv[1:]`)."""
    return tyro.cli(PipelineConfig, args=argv, description=__doc__.splitlines()[0])


def main(argv=None) -> int:
    from tqdm import tqdm

    from hrljax.agents.runs import load_run
    from hrljax.io.cache import enable_compilation_cache

    cfg = parse(argv)
    enable_compilation_cache()
    made = stages_lib.provenance("hrljax.pipelines.panda", argv)
    t0 = time.perf_counter()
    log = stages_lib.log_line
    todo = stages(cfg)
    # one bar: the trainings, the four controllers' evaluations, the sweep, the penalty rows, the video
    bar = tqdm(total=len(todo) + 4 + 1 + (len(todo) - 3) + int(cfg.video), unit="stage", desc="panda",
               disable=not cfg.progress, dynamic_ncols=True)
    dirs, training = {}, {}
    for st in todo:
        s0 = time.perf_counter()
        bar.set_postfix_str(f"train {st['name']}")
        dirs[st["name"]] = stages_lib.run_stage(st["runs_dir"], st["env"], "ddpg", st["seeds"], st["config"],
                                                fresh=cfg.fresh, progress=False, log=log, tag="panda",
                                                env_overrides=st["env_overrides"])
        bar.update(1)
        rows = read_metrics(dirs[st["name"]])
        training[st["name"]] = {"steps": st["config"].total_steps, "seeds": st["seeds"],
                                "wall_s": stages_lib.run_seconds(dirs[st["name"]], fallback=time.perf_counter() - s0),
                                "steps_to_50": steps_to(rows, "episode_success", 0.5),
                                "final_success": rows[-1].get("episode_success"),
                                "final_collision": rows[-1].get("episode_collision")}
    train_wall = time.perf_counter() - t0
    key = jax.random.PRNGKey(2021)
    ctrl = Controllers({k: dirs[k] for k in ("monolithic", "reach", "avoid")})
    env = ctrl.env
    p = ctrl.params
    taus = lambda t: jnp.full((cfg.seeds,), t, jnp.float32)  # noqa: E731
    policies = {"monolithic": (ctrl.flat("monolithic"), p["monolithic"]),
                "hybrid": (ctrl.hybrid(), (p["reach"], p["avoid"], taus(cfg.tau_hyb))),
                "reach alone": (ctrl.flat("reach", slice(0, 17)), p["reach"]),
                "avoid alone": (ctrl.flat("avoid"), p["avoid"])}
    random_rows, scen_raw = {}, {}
    for name, (policy, params) in policies.items():
        bar.set_postfix_str(f"evaluate {name}")
        out, per_episode = evaluate(env, policy, params, key, cfg.eval_episodes)
        random_rows[name] = _summary(_rates(out))
        random_rows[name]["wall_s_per_episode"] = {"mean": per_episode, "std": 0.0, "per_seed": []}
        if name in ("monolithic", "hybrid"):
            scen_raw[name] = evaluate_scenarios(env, policy, params, key)
        bar.update(1)
    n_scen = scen_raw["monolithic"]["success"].shape[1]
    scenarios = {"per_scenario": [{n: _summary({"success": scen_raw[n]["success"][:, i],
                                                  "collision": (scen_raw[n]["collision"][:, i] > 0).astype(float)})
                                   for n in scen_raw} for i in range(n_scen)],
                 "all": {n: _summary({"success": scen_raw[n]["success"].mean(1),
                                      "collision": (scen_raw[n]["collision"] > 0).mean(1)}) for n in scen_raw}}
    bar.set_postfix_str("τ_hyb sweep")
    sweep = {}
    for tau in cfg.tau_hyb_sweep:
        if not tau > env.unwrapped.config.tau_o:
            raise ValueError(f"tau_hyb_sweep value {tau!r} must exceed tau_o={env.unwrapped.config.tau_o!r}")
        out, _ = evaluate(env, ctrl.hybrid(), (p["reach"], p["avoid"], taus(tau)), key, cfg.eval_episodes)
        sweep[f"{tau:g}"] = _summary(_rates(out))
    bar.update(1)
    pc = env.unwrapped.config
    penalties = [dict(p_o=pc.p_o, p_s=pc.p_s, steps=cfg.mono_steps,
                      **{k: random_rows["monolithic"][k] for k in ("success", "collision", "return")})]
    for st in todo[3:]:
        bar.set_postfix_str(f"evaluate {st['name']}")
        loaded = load_run(dirs[st["name"]])
        out, _ = evaluate(env, lambda prm, s, k, act=loaded.trainer.act: act(prm, s.obs), _seed_params(loaded), key,
                          cfg.eval_episodes)
        p_o, p_s = st["penalty"]
        penalties.append(dict(p_o=p_o, p_s=p_s, steps=st["config"].total_steps, **_summary(_rates(out))))
        bar.update(1)
    out_dir = pathlib.Path(cfg.out)
    curves = plot_training(dirs, out_dir / "training.png")
    res = {"provenance": made,
           "meta": {"seeds": cfg.seeds, "eval_episodes": cfg.eval_episodes, "episode_length": env.episode_length,
                    "tau_o": pc.tau_o, "tau_s": pc.tau_s, "tau_hyb": cfg.tau_hyb, "cpus": os.cpu_count(),
                    "code": code_fingerprint(), "reward_margin": cfg.reward_margin,
                    "wall_s": time.perf_counter() - t0, "train_wall_s": train_wall,
                    "config": {**dataclasses.asdict(cfg), "out": stages_lib.relative(cfg.out), "runs_dir": stages_lib.relative(cfg.runs_dir)},
                    "runs": {k: stages_lib.relative(v) for k, v in dirs.items()}, "curves": curves.name, "video": None},
           "random": random_rows, "scenarios": scenarios, "tau_hyb_sweep": sweep, "penalties": penalties,
           "training": training}
    res["claims"] = check_claims(res)
    out_dir.mkdir(parents=True, exist_ok=True)

    def write():
        (out_dir / "result.json").write_text(json.dumps(res, indent=1) + "\n")
        (out_dir / "result.md").write_text(markdown(res))

    write()  # the numbers are safe before the video is rendered
    if cfg.video:
        bar.set_postfix_str("video")
        video = render_both(ctrl, out_dir, cfg.tau_hyb, log)
        res["meta"]["video"] = None if video is None else pathlib.Path(video).name
        write()
        bar.update(1)
    bar.close()
    print(markdown(res))
    print(stages_lib.written(out_dir, stages_lib.relative(cfg.runs_dir)))
    return 0


def render_both(ctrl: Controllers, out_dir: pathlib.Path, tau_hyb: float, log=print) -> str | None:
    """One video, both controllers in fixed scenario 0 (seed 0 of each), one after the other."""
    from hrljax.envs.panda import scenario_params
    from hrljax.video import NoGL, default_suffix, record_episode, render

    env = ctrl.env
    first = lambda tree: jax.tree.map(lambda x: x[0], tree)  # noqa: E731
    mono_p = first(ctrl.params["monolithic"])
    hyb_p = (first(ctrl.params["reach"]), first(ctrl.params["avoid"]), jnp.float32(tau_hyb))
    mono, hyb = ctrl.flat("monolithic"), ctrl.hybrid()
    key = jax.random.PRNGKey(0)
    episodes = [record_episode(env, lambda s, k: mono(mono_p, s, k), key, params=scenario_params(0), on_state=True),
                record_episode(env, lambda s, k: hyb(hyb_p, s, k), key, params=scenario_params(0), on_state=True)]
    joined = {k: np.concatenate([e[k] for e in episodes]) for k in ("qpos", "mocap_pos", "mocap_quat")}
    try:
        suffix = default_suffix()
        path = str(render(env, joined, out_dir / f"mono_then_hybrid{suffix}", camera="side"))
        log(f"[panda] video (monolithic, then hybrid, scenario 0): {path}")
        return path
    except NoGL as err:
        log(f"[panda] no video: {err}")
        return None


if __name__ == "__main__":
    raise SystemExit(main())
