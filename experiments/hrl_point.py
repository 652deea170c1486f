"""HIRO, its manager variants and TD3 on the Point envs, 5 vmapped seeds per run →
`benchmarks/hrl_point/result.json` (its summary table `result.md`) and `benchmarks/hrl_point/curves.png`.

`python -m experiments.hrl_point --algos hiro hiro_random --envs point_maze [--seeds 5]
[--total-steps 1000000] [--set critic_lr=1e-3 ...] [--env-set observe_block=true ...] [--runs-dir runs]
[--plot-only] [--seed-lines point_push:hiro point_push:hiro_obs_lags10_20 ...] [--windows OUT_JSON]
[--greedy point_push:hiro ... --episodes 100]`; `--greedy`, `--windows` and `--seed-lines` alone
train nothing (with `--algos` or `--envs` they follow the training).

Each (algo, env) is one program: `vmap` over the seeds of the registered algorithm's default
config (the dissertation's Point settings, `docs/studies/hrl.md`; TD3 uses those of
`experiments/point_maze_td3.py`) with `total_steps` per seed. After every chunk the
100-episode average return of every seed is updated, and a run stops early once every seed's
average is ≥ 90 (the dissertation's "solved"; `--keep-going` trains on to the budget, to see whether
they stay). For HIRO and its managers the average is exact: the
worker keeps the returns of its last 100 finished episodes in its state (the frozen-worker
test reads the same ring). For TD3 it counts each chunk's mean return once per episode the chunk
finished, as in `point_maze_td3.py`; so do the rows marked `"window": "chunk
means"`; `--windows` compares the two counts on the older rows whose runs are still on disk
(written to the JSON file it names). Rows are merged into the
JSON by (label, env), the label being the algo unless `--label` names a variant, so runs can be
made one at a time; the PNG (one panel per env, one line per algo at its current defaults, mean ±
std over seeds, as the dissertation's Figure 4.1) is redrawn from all rows, and the labelled variants go
to `curves_variants.png`. A config trained on several draws of seeds (`--seed S`)
gets a table of its draws in the markdown and, per draw, how many seeds are solved after each
chunk in `curves_draws.png` (`draws`): whether it solves every draw, and when.

The trained seeds are kept as a run directory, `<runs-dir>/<env>/<algo>/<time>-hrl_point/`
(`config.json`, a checkpoint of the final state, the layout of `make train`, and
`returns.json`, the window), so `make sweep` (`hrljax.eval.sweep`) finds them as five
instances. `--resume RUN_DIR --extend LABEL --total-steps N --label NEW` continues such a run
from its checkpoint to `N` steps per seed (its algo, env, env overrides, seeds and config are
read from the run directory) and writes row `NEW`: row `LABEL`'s curve followed by the new
chunks. A chunk does not depend on the step budget, so the result is bit for bit the run that
the longer budget would have made, without training its first part again.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import functools
import json
import pathlib
import time

import jax
import numpy as np

from hrljax.agents.common.acting import evaluate_trainer
from hrljax.agents.hrl.flat import field_default, with_overrides
from hrljax.agents.registry import agent
from hrljax.agents.td3 import TD3Config
from hrljax.batching import SEED_AXIS
from hrljax.eval.runs import load_run, without_buffers
from hrljax.io.cache import enable_compilation_cache
from hrljax.io.checkpoint import Checkpointer
from hrljax.io.logging import write_config
from hrljax.runner import RunConfig

ROOT = pathlib.Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "hrl_point" / "result.json"
PLOT = ROOT / "benchmarks" / "hrl_point" / "curves.png"
SOLVED = 90.0
DEFAULT_ALGOS = ["hiro"]
"""What a run trains when `--algos` is not given (and `--envs` is, or no evaluation flag is)."""
DEFAULT_ENVS = ["point_maze"]
"""Where it trains when `--envs` is not given."""
RING = 100
"""Length of HIRO's own ring of finished episodes' returns (`HIROWorkerState.recent`)."""


def config_for(algo: str, total_steps: int, overrides: dict | None = None):
    """The run's config: the algorithm's defaults, or the dissertation TD3 settings for `td3`,
    with `overrides` (field → value; a hierarchy's also `level.field`, `with_overrides`) on top."""
    if algo == "td3":
        config = TD3Config(num_envs=16, total_steps=total_steps, chunk_steps=8_000, learning_starts=10_000,
                           batch_size=64, buffer_size=100_000, actor_lr=3e-4, critic_lr=1e-3,
                           actor_hidden=(128, 128), critic_hidden=(128, 128), exploration_noise=0.2,
                           updates_per_step=4)
        return dataclasses.replace(config, **(overrides or {}))
    # a hierarchy: `worker.critic_lr`-style names, or the flat config's names in their old meaning
    return with_overrides(agent(algo)[0], overrides or {}, total_steps=total_steps)


def parse_overrides(items: list[str], algo: str) -> dict:
    """`["critic_lr=1e-3", …]` → typed field values of `algo`'s config (ValueError names a bad one)."""
    out = {}
    for item in items:
        name, sep, text = item.partition("=")
        known, default = field_default(agent(algo)[0], name) if sep else (False, None)
        if not known:
            raise ValueError(f"--set {item!r}: expected field=value with a field of {algo}'s config")
        out[name] = json.loads(text) if not isinstance(default, str) else text
        if isinstance(default, tuple):
            out[name] = tuple(out[name])
    return out


def save_run(runs_dir: pathlib.Path, algo: str, env_name: str, seeds: int, config, state, num_chunks: int,
             env_overrides: tuple[str, ...] = (), returns: list[list[float]] | None = None,
             seed: int = 0) -> pathlib.Path:
    """The trained seeds as a `make train`-style run directory (config + final checkpoint), with
    `returns.json`: per seed, the episode returns of the last window, as `run` counts them
    (what `--resume` carries on from)."""
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    run_dir = runs_dir / env_name / algo / f"{stamp}-hrl_point"
    write_config(run_dir, run=RunConfig(env=env_name, algo=algo, seed=seed, num_seeds=seeds, runs_dir=str(runs_dir),
                                        env_overrides=tuple(env_overrides)),
                 agent=config)
    ckpt = Checkpointer(run_dir / "checkpoints", max_to_keep=1)
    ckpt.save(num_chunks, state)
    ckpt.close()
    if returns is not None:
        (run_dir / "returns.json").write_text(json.dumps({"chunk": num_chunks, "returns": returns}) + "\n")
    return run_dir


def window_from_ring(state, window: int) -> list[list[float]] | None:
    """Per seed, the returns in the trainer's own ring of finished episodes (HIRO's worker keeps
    the last 100, `recent` [seeds, 100] and `recent_count` [seeds]), oldest first; None for
    a trainer without one."""
    ws = getattr(state, "worker", None)
    if ws is None or not hasattr(ws, "recent"):
        return None
    out = []
    for ring, count in zip(np.asarray(ws.recent), np.asarray(ws.recent_count)):
        n, size = int(count), ring.shape[0]
        ordered = np.roll(ring, -(n % size)) if n >= size else ring[:n]  # slot n % size is the oldest
        out.append([float(x) for x in ordered][-window:])
    return out


def _overrides_of(algo: str, config) -> dict:
    """The fields of `config` that differ from `config_for`'s (`total_steps` aside)."""
    base = config_for(algo, config.total_steps)
    out = {}
    for f in dataclasses.fields(config):
        new, old = getattr(config, f.name), getattr(base, f.name)
        if dataclasses.is_dataclass(new) and type(new) is type(old):  # a level: its own changed fields
            out.update({f"{f.name}.{g.name}": getattr(new, g.name) for g in dataclasses.fields(new)
                        if getattr(new, g.name) != getattr(old, g.name)})
        elif new != old:
            out[f.name] = new
    return out


def run(algo: str, env_name: str, seeds: int, total_steps: int, window: int = 100, overrides: dict | None = None,
        runs_dir: pathlib.Path | None = None, env_overrides: tuple[str, ...] = (),
        resume: pathlib.Path | None = None, previous: dict | None = None, stop_when_solved: bool = True,
        seed: int = 0) -> dict:
    """Trains `seeds` seeds of `algo` on `env_name` (its config changed by `env_overrides`,
    `"field=value"` strings as `make train`'s) in one vmapped program (saved under
    `runs_dir` when given). It stops after the first chunk at which every seed's average is
    ≥ `SOLVED` (the row's `solved_at`), unless `stop_when_solved` is False: then it
    trains to `total_steps`, so the row shows whether the seeds stay there. Seed i of the run
    starts from `split(PRNGKey(seed), seeds)[i]` (as `make train`'s `--seed`), so another
    `seed` is another draw of every seed.

    With `resume` (a run directory of this script), the run's own algo, env, env overrides,
    seeds and config are used instead (`total_steps` replaced), training continues from its
    checkpoint, and `previous` (its row) supplies the curve and wall-clock so far.
    """
    resumed_from = None
    if resume is not None:
        loaded = load_run(resume)
        algo, env_name, env = loaded.algo, loaded.env_name, loaded.env
        seeds = loaded.instances
        seed = loaded.seed
        env_overrides = loaded.env_overrides
        config = dataclasses.replace(loaded.config, total_steps=total_steps)
        overrides = _overrides_of(algo, config)
    else:
        env = RunConfig(env=env_name, algo=algo, num_seeds=seeds, env_overrides=tuple(env_overrides)).make_env()
        config = config_for(algo, total_steps, overrides)
    trainer = agent(algo)[1](config, env)
    chunk = jax.jit(jax.vmap(trainer.chunk, axis_name=SEED_AXIS))  # hrljax.batching
    t0 = time.perf_counter()
    if resume is None:
        state, start = jax.jit(jax.vmap(trainer.init))(jax.random.split(jax.random.PRNGKey(seed), seeds)), 0
    else:
        state, start = loaded.state, loaded.step
    # HIRO keeps the exact last 100 returns; other trainers' windows count each chunk's mean return
    # once per episode it finished
    exact = window == RING and window_from_ring(state, window) is not None
    returns, curve = [[] for _ in range(seeds)], []
    if resume is not None:
        steps_done = int(np.asarray(state.steps)[0]) if hasattr(state, "steps") else None
        curve = list(previous["curve"]) if previous else []
        if curve and steps_done is not None and curve[-1]["steps"] != steps_done:
            raise ValueError(f"--resume {resume}: its checkpoint is at {steps_done:,} steps per seed, but the row "
                             f"it extends ends at {curve[-1]['steps']:,}")
        if start >= trainer.num_chunks:
            raise ValueError(f"--resume {resume}: already at chunk {start}; --total-steps {total_steps:,} "
                             f"adds no chunk of {config.chunk_steps:,} steps")
        t0 -= previous["wall_s"] if previous else 0.0
        saved = resume / "returns.json"
        if exact:
            source = "the trainer's ring of the last 100 returns"
        elif saved.exists():
            returns, source = json.loads(saved.read_text())["returns"], "returns.json"
        else:
            source = "nothing (an empty window)"
        resumed_from = {"run_dir": str(resume), "chunk": start, "steps": steps_done,
                        "extends": previous.get("label") if previous else None,
                        "extends_window": previous.get("window", "chunk means") if previous else None,
                        "window_from": source}
        print(f"resumed {resume} at chunk {start}/{trainer.num_chunks}; the 100-episode window from {source}",
              flush=True)
    solved_at = previous.get("solved_at") if previous else None
    for i in range(start, trainer.num_chunks):
        state, m = chunk(state)
        jax.block_until_ready(state)
        if exact:
            returns = window_from_ring(state, window)
        else:
            ended, ret = np.asarray(m["episodes"]), np.asarray(m["episode_return"])
            for s in range(seeds):
                if ended[s] > 0 and np.isfinite(ret[s]):
                    returns[s].extend([float(ret[s])] * int(ended[s]))
        avg = [float(np.mean(r[-window:])) if r else float("nan") for r in returns]
        steps = int(np.asarray(m["steps"])[0])
        wall = time.perf_counter() - t0
        curve.append({"steps": steps, "wall_s": wall, "avg100": avg})
        print(f"{algo} {env_name} chunk {i + 1}/{trainer.num_chunks} steps {steps:,} {wall:6.0f} s  "
              f"avg100 {' '.join(f'{a:6.1f}' for a in avg)}", flush=True)
        if all(np.isfinite(avg)) and min(avg) >= SOLVED:
            solved_at = solved_at or {"steps": steps, "wall_s": wall}
            if stop_when_solved:
                break
    final = curve[-1]["avg100"]
    wall = time.perf_counter() - t0
    saved = None if runs_dir is None else str(save_run(runs_dir, algo, env_name, seeds, config, state, i + 1,
                                                       env_overrides, [r[-window:] for r in returns], seed))
    return {"algo": algo, "env": env_name, "seeds": seeds, "seed": seed, "total_steps": total_steps, "solved_at": solved_at,
            "stop_when_solved": stop_when_solved,
            "resumed_from": resumed_from, "window": "exact" if exact else "chunk means",
            "overrides": {k: list(v) if isinstance(v, tuple) else v for k, v in (overrides or {}).items()},
            "env_overrides": list(env_overrides),
            "run_dir": saved,
            "seeds_solved": int(sum(a >= SOLVED for a in final if np.isfinite(a))), "final_avg100": final,
            "first_solved_steps": first_solved(curve), "wall_s": wall, "curve": curve}


def first_solved(curve: list[dict]) -> list[int | None]:
    """Per seed, the env steps at which its 100-episode average first reached `SOLVED`
    (None: never). The dissertation trains each model "until a set solution threshold" (its
    §4.1), so this is when its protocol would have stopped that seed; `seeds_solved` counts the
    seeds still at or above it at the end (or when every seed was at once)."""
    out: list[int | None] = [None] * len(curve[0]["avg100"])
    for point in curve:
        for s, a in enumerate(point["avg100"]):
            if out[s] is None and np.isfinite(a) and a >= SOLVED:
                out[s] = point["steps"]
    return out


def _sets(row: dict) -> str:
    """`row`'s agent and env overrides as `--set` and `--env-set` words ("" for none)."""
    return " ".join([f"{k}={v}" for k, v in row.get("overrides", {}).items()] + list(row.get("env_overrides", [])))


def crossing(curve: list[dict]) -> int | None:
    """The env steps of the first chunk at which every seed's 100-episode average was ≥ `SOLVED`
    at once, the script's stopping rule (None: never)."""
    for point in curve:
        if np.all(np.asarray(point["avg100"], float) >= SOLVED):  # NaN (no episode finished yet) is not
            return point["steps"]
    return None


def draws(rows: list[dict], min_draws: int = 2) -> list[dict]:
    """The configs trained on at least `min_draws` draws of seeds (`--seed S`: seed i trains
    from `split(PRNGKey(S), seeds)[i]`; rows before `--seed` existed are draw 0). A config is
    (env, algo, agent overrides, env overrides); the label and the budget are not part of it. Per
    draw the row that trained furthest stands for it (a resumed row's curve includes the run it
    extends). Each entry: `env`, `algo`, `sets` (the overrides as `--set`/`--env-set`
    words) and `draws`, one dict per draw in seed order with its row's `label`, `curve`,
    `budget` and `trained` [env steps per seed], `crossed_at` (`crossing`),
    `solved_at_end` and `seeds`, and `greedy_success` (per seed, or None if not evaluated)."""
    groups: dict[tuple, dict[int, dict]] = {}
    for r in rows:
        key = (r["env"], r["algo"], json.dumps(r.get("overrides", {}), sort_keys=True),
               tuple(sorted(r.get("env_overrides", []))))
        by_draw = groups.setdefault(key, {})
        held = by_draw.get(r.get("seed", 0))
        if held is None or r["curve"][-1]["steps"] > held["curve"][-1]["steps"]:
            by_draw[r.get("seed", 0)] = r
    out = []
    for (env, algo, *_), by_draw in sorted(groups.items()):
        if len(by_draw) < min_draws:
            continue
        out.append({"env": env, "algo": algo, "sets": _sets(next(iter(by_draw.values()))), "draws": [
            {"draw": d, "label": r.get("label", r["algo"]), "curve": r["curve"], "budget": r["total_steps"],
             "trained": r["curve"][-1]["steps"], "crossed_at": crossing(r["curve"]),
             "solved_at_end": r["seeds_solved"], "seeds": r["seeds"],
             "greedy_success": r.get("greedy", {}).get("success_rate")}
            for d, r in sorted(by_draw.items())]})
    return out


def exact_finals(rows: list[dict]) -> list[dict]:
    """For every row counted by chunk means whose run directory still exists and whose trainer
    keeps a ring (HIRO's), its final averages both ways: how far the old count was from the exact
    one (`--windows`)."""
    out = []
    for r in rows:
        d = r.get("run_dir")
        if r.get("window") == "exact" or not d or not pathlib.Path(d).is_dir():
            continue
        ring = window_from_ring(load_run(d).state, RING)
        if ring is None:
            continue
        exact = [float(np.mean(x)) if x else float("nan") for x in ring]
        out.append({"env": r["env"], "label": r.get("label", r["algo"]), "steps": r["curve"][-1]["steps"],
                    "final_chunk_means": r["final_avg100"], "final_exact": exact,
                    "solved_chunk_means": int(sum(a >= SOLVED for a in r["final_avg100"])),
                    "solved_exact": int(sum(a >= SOLVED for a in exact))})
        print(f"{out[-1]['env']} {out[-1]['label']}: chunk means {np.round(r['final_avg100'], 1).tolist()} "
              f"({out[-1]['solved_chunk_means']} ≥ {SOLVED:g}), exact {np.round(exact, 1).tolist()} "
              f"({out[-1]['solved_exact']})", flush=True)
    return out


def greedy(run_dir: str | pathlib.Path, episodes: int, seed: int = 0) -> dict:
    """Per trained seed of `run_dir`, the greedy policy (no exploration noise, no learning) on
    `episodes` fresh episodes: its success rate (the task ended the episode) and mean return.
    The training average mixes in exploration and a policy that changes as it learns; this is
    what the policy that training stopped with does."""
    loaded = load_run(run_dir)
    keys = jax.random.split(jax.random.PRNGKey(seed), loaded.instances)
    one = functools.partial(evaluate_trainer, loaded.trainer, loaded.env, num_episodes=episodes)
    result = jax.jit(jax.vmap(one))(without_buffers(loaded.state, batch_dims=1), keys)
    return {"episodes": episodes, "seed": seed, "success_rate": np.asarray(result.success).mean(axis=1).tolist(),
            "mean_return": np.asarray(result.returns).mean(axis=1).tolist()}


def window_of(row: dict) -> str:
    """How `row`'s 100-episode averages were counted (`summary`'s "window" column)."""
    if row.get("window") != "exact":
        return "chunks"
    resumed = row.get("resumed_from")
    if resumed and resumed.get("extends_window") == "chunk means":
        return f"exact from {resumed['steps']:,}"
    return "exact"


def summary(rows: list[dict]) -> str:
    """A markdown table of every row: seeds at or above 90 at the end, seeds that ever reached it,
    each seed's peak and final 100-episode average, wall-clock."""
    lines = ["# HIRO, its managers and TD3 on the Point envs (`python -m experiments.hrl_point`)", "",
             f"5 vmapped seeds per row on 2 cores; \"solved at end\": seeds whose 100-episode average is ≥ {SOLVED:g} "
             "when the run stopped (at its step budget, or once every seed was at once); \"ever ≥ 90\": seeds whose "
             "average reached it at some point (where the dissertation's train-until-threshold protocol would have "
             "stopped them). Overrides are `--set` (agent) and `--env-set` (env) fields; rows without are the "
             "defaults. \"window\": `exact` averages each seed's last 100 episodes (HIRO's own ring, the "
             "newer rows), `chunks` counts each chunk's mean return once per episode it finished (earlier rows, TD3); "
             "`exact from N` is a resumed row whose curve is exact from N steps on.", "",
             "| env | label | overrides | steps/seed | solved at end | ever ≥ 90 | peak avg100 per seed | "
             "final avg100 per seed | window | wall s |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: (r["env"], r.get("label", r["algo"]) != r["algo"], r.get("label", r["algo"]))):
        ever = [s for s in first_solved(r["curve"]) if s is not None]
        peak = np.nanmax(np.array([c["avg100"] for c in r["curve"]], float), axis=0)
        steps = r["curve"][-1]["steps"]
        lines.append(f"| {r['env']} | {r.get('label', r['algo'])} | {_sets(r) or '–'} | {steps:,} | "
                     f"{r['seeds_solved']}/{r['seeds']} | {len(ever)}/{r['seeds']} | "
                     f"{' '.join(f'{a:.0f}' for a in peak)} | {' '.join(f'{a:.0f}' for a in r['final_avg100'])} | "
                     f"{window_of(r)} | {r['wall_s']:.0f} |")
    evaluated = [r for r in rows if "greedy" in r]
    if evaluated:
        lines += ["", "Greedy evaluation (`--greedy ENV:LABEL`): each seed's final policy without exploration noise "
                  "or learning, on fresh episodes.", "",
                  "| env | label | episodes per seed | success rate per seed | mean return per seed |",
                  "|---|---|---|---|---|"]
        for r in sorted(evaluated, key=lambda r: (r["env"], r.get("label", r["algo"]))):
            g = r["greedy"]
            lines.append(f"| {r['env']} | {r.get('label', r['algo'])} | {g['episodes']} | "
                         f"{' '.join(f'{x:.2f}' for x in g['success_rate'])} | "
                         f"{' '.join(f'{x:.1f}' for x in g['mean_return'])} |")
    groups = draws(rows)
    if groups:
        lines += ["", "Draws of seeds (`--seed S`): each config run on more than one draw of its seeds, one line per "
                  "draw, the row that trained furthest standing for it (a resumed row includes the run it extends). "
                  f"\"crossed\": the first chunk at which every seed was ≥ {SOLVED:g} at once, the stopping rule. "
                  "Curves: `*_draws.png`.", "",
                  "| env | overrides | draw | row | budget | trained | crossed at | solved at end | "
                  "greedy success per seed |", "|---|---|---|---|---|---|---|---|---|"]
        for g in groups:
            for d in g["draws"]:
                crossed = f"{d['crossed_at']:,}" if d["crossed_at"] is not None else "never"
                success = " ".join(f"{x:.2f}" for x in d["greedy_success"]) if d["greedy_success"] else "–"
                lines.append(f"| {g['env']} | {g['sets'] or '–'} | {d['draw']} | {d['label']} | {d['budget']:,} | "
                             f"{d['trained']:,} | {crossed} | {d['solved_at_end']}/{d['seeds']} | {success} |")
        lines.append("")
        for g in groups:
            at = [d["crossed_at"] for d in g["draws"] if d["crossed_at"] is not None]
            lines.append(f"- {g['env']}, {g['algo']} {g['sets'] or '(defaults)'}: **{len(at)} of {len(g['draws'])} "
                         f"draws crossed**{' (at ' + ', '.join(f'{a:,}' for a in at) + ' steps)' if at else ''}.")
    return "\n".join(lines) + "\n"


def plot(rows: list[dict], path: pathlib.Path) -> None:
    """One panel per env, one line per row (an algo or a labelled variant): mean ± std over seeds of
    the 100-episode average."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hrljax.eval.plots import save_figure

    envs = sorted({r["env"] for r in rows})
    panels = {env: sorted((r for r in rows if r["env"] == env), key=lambda r: r.get("label", r["algo"]))
              for env in envs}
    most = max(len(p) for p in panels.values())
    # The legend goes below the axes, where it hides no curve; the figure grows with its entries.
    fig, axes = plt.subplots(1, len(envs), figsize=(5 * len(envs), 3.8 + 0.17 * most), squeeze=False)
    colours = plt.get_cmap("tab10" if most <= 10 else "tab20").colors
    for ax, env in zip(axes[0], envs):
        for i, r in enumerate(panels[env]):
            colour = colours[i % len(colours)]
            steps = np.array([p["steps"] for p in r["curve"]])
            avg = np.array([p["avg100"] for p in r["curve"]], dtype=float)
            mean, std = np.nanmean(avg, axis=1), np.nanstd(avg, axis=1)
            ax.plot(steps, mean, color=colour,
                    label=f"{r.get('label', r['algo'])} ({r['seeds_solved']}/{r['seeds']} solved)")
            ax.fill_between(steps, mean - std, mean + std, color=colour, alpha=0.2 if most <= 4 else 0.08)
        ax.axhline(SOLVED, color="grey", lw=0.8, ls="--")
        ax.set(title=env, xlabel="env steps per seed", ylabel="100-episode average return")
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), frameon=False)
    save_figure(fig, path)


def plot_seeds(rows: list[dict], path: pathlib.Path) -> None:
    """One panel per row, one line per seed: where the mean ± std of `plot` hides whether
    seeds learn and stay, or learn and collapse."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hrljax.eval.plots import save_figure

    fig, axes = plt.subplots(1, len(rows), figsize=(4.2 * len(rows), 3.4), squeeze=False, sharey=True)
    for ax, r in zip(axes[0], rows):
        steps = np.array([p["steps"] for p in r["curve"]])
        avg = np.array([p["avg100"] for p in r["curve"]], dtype=float)
        for s in range(avg.shape[1]):
            ax.plot(steps, avg[:, s], lw=1, label=f"seed {s}")
        ax.axhline(SOLVED, color="grey", lw=0.8, ls="--")
        ever = sum(x is not None for x in first_solved(r["curve"]))
        ax.set(title=f"{r['env']}: {r.get('label', r['algo'])}\n{r['seeds_solved']}/{r['seeds']} at the end, "
                     f"{ever}/{r['seeds']} ever ≥ {SOLVED:g}", xlabel="env steps per seed")
        ax.title.set_fontsize(8)
    axes[0][0].set_ylabel("100-episode average return")
    axes[0][-1].legend(fontsize=6)
    save_figure(fig, path)


def plot_draws(groups: list[dict], path: pathlib.Path) -> None:
    """One panel per config of `draws`, one step line per draw of seeds: how many of its seeds
    had a 100-episode average ≥ `SOLVED` after each chunk. It shows what the mean ± std of
    `plot` cannot: whether a config solves every draw, and when."""
    import textwrap

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hrljax.eval.plots import save_figure

    fig, axes = plt.subplots(1, len(groups), figsize=(4.6 * len(groups), 4.6), squeeze=False, sharey=True)
    colours = plt.get_cmap("tab10").colors
    for ax, g in zip(axes[0], groups):
        for i, d in enumerate(g["draws"]):
            steps = np.array([p["steps"] for p in d["curve"]])
            avg = np.array([p["avg100"] for p in d["curve"]], dtype=float)
            crossed = f"{d['crossed_at'] / 1e6:.2f}M" if d["crossed_at"] is not None else "never"
            ax.step(steps / 1e6, np.sum(avg >= SOLVED, axis=1), where="post", lw=1.2,
                    color=colours[i % len(colours)], label=f"draw {d['draw']}: crossed {crossed}")
        n = len(g["draws"])
        crossed_draws = sum(d["crossed_at"] is not None for d in g["draws"])
        title = f"{g['env']}, {g['algo']} {g['sets'] or '(defaults)'}"
        ax.set_title("\n".join(textwrap.wrap(title, 48)) + f"\n{crossed_draws} of {n} draws crossed", fontsize=8)
        ax.set(xlabel="env steps per seed [millions]", yticks=range(g["draws"][0]["seeds"] + 1))
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.2), frameon=False, ncol=2)
    axes[0][0].set_ylabel(f"seeds with 100-episode average ≥ {SOLVED:g}")
    save_figure(fig, path)


def _read_rows(out: pathlib.Path) -> list[dict]:
    """The rows of `out` (`hrl_point.json`), or none when it does not exist yet."""
    return json.loads(out.read_text())["runs"] if out.exists() else []


def _by_key(rows: list[dict]) -> dict[str, dict]:
    """Rows by `ENV:LABEL`, as `--greedy` and `--seed-lines` name them."""
    return {f"{r['env']}:{r.get('label', r['algo'])}": r for r in rows}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--algos", nargs="+", default=None, help=f"algorithms to train (default: {' '.join(DEFAULT_ALGOS)})")
    p.add_argument("--envs", nargs="+", default=None, help=f"envs to train on (default: {' '.join(DEFAULT_ENVS)})")
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--seed", type=int, default=0, help="seed i trains from split(PRNGKey(SEED), SEEDS)[i]")
    p.add_argument("--total-steps", type=int, default=1_000_000)
    p.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE",
                   help="config overrides for every algo (JSON values), e.g. critic_lr=1e-3")
    p.add_argument("--env-set", nargs="*", default=[], metavar="FIELD=VALUE",
                   help="env config overrides (as make train's --env-overrides), e.g. observe_block=true")
    p.add_argument("--label", default=None, help="row name (default: the algo); rows merge by (label, env)")
    p.add_argument("--runs-dir", default=str(ROOT / "runs"), help="where the trained seeds are saved")
    p.add_argument("--out", default=str(OUT))
    p.add_argument("--plot", default=str(PLOT))
    p.add_argument("--plot-only", action="store_true", help="redraw the PNG and the table from the JSON")
    p.add_argument("--greedy", nargs="*", default=[], metavar="ENV:LABEL",
                   help="evaluate these rows' final policies greedily (their run directories must exist)")
    p.add_argument("--episodes", type=int, default=100, help="episodes per seed for --greedy")
    p.add_argument("--windows", default=None, metavar="OUT_JSON",
                   help="write the exact final averages of the older rows whose run directories still exist")
    p.add_argument("--resume", default=None, metavar="RUN_DIR",
                   help="continue this run directory of the script to --total-steps (its algo, env and config)")
    p.add_argument("--extend", default=None, metavar="LABEL",
                   help="with --resume: the row of that run, whose curve the new row continues")
    p.add_argument("--keep-going", action="store_true",
                   help="train to --total-steps even after every seed's average is >= 90 (default: stop there)")
    p.add_argument("--seed-lines", nargs="*", default=[], metavar="ENV:LABEL",
                   help="rows drawn seed by seed, one panel each, into <plot stem>_seeds.png")
    args = p.parse_args(argv)
    out = pathlib.Path(args.out)
    rows = _read_rows(out)
    if args.resume is not None:
        if args.set or args.env_set or args.seed != 0:
            raise SystemExit("--resume: the run's own config is used; --set, --env-set and --seed do not apply")
        if args.label is None:
            raise SystemExit("--resume needs --label (the new row's name)")
        resume = pathlib.Path(args.resume)
        if not (resume / "config.json").exists():
            raise SystemExit(f"--resume {resume}: not a run directory (no config.json)")
        saved = json.loads((resume / "config.json").read_text())["run"]
        previous = None
        if args.extend is not None:
            found = [r for r in rows if (r.get("label", r["algo"]), r["env"]) == (args.extend, saved["env"])]
            if not found:
                raise SystemExit(f"--extend {args.extend}: no row of that label for {saved['env']} in {out}")
            previous = found[0]
        jobs = [(saved["algo"], saved["env"], dict(resume=resume, previous=previous))]
    elif args.algos is None and args.envs is None and (args.greedy or args.windows or args.seed_lines):
        jobs = []  # only evaluating or drawing rows already in the JSON: train nothing
    else:
        jobs = [(algo, env, {}) for env in args.envs or DEFAULT_ENVS for algo in args.algos or DEFAULT_ALGOS]
    if not args.plot_only:
        enable_compilation_cache()
        for algo, env, resuming in jobs:
            row = run(algo, env, args.seeds, args.total_steps,
                      overrides=None if resuming else parse_overrides(args.set, algo),
                      runs_dir=pathlib.Path(args.runs_dir), env_overrides=tuple(args.env_set),
                      stop_when_solved=not args.keep_going, seed=args.seed, **resuming)
            row["label"] = args.label or algo
            # re-read: another run may have written its row since this one started (two runs at
            # once would otherwise lose a row)
            rows = _read_rows(out)
            rows = [r for r in rows if (r.get("label", r["algo"]), r["env"]) != (row["label"], env)] + [row]
            out.write_text(json.dumps({"runs": rows}, indent=1) + "\n")
            ever = sum(s is not None for s in row["first_solved_steps"])
            print(f"{algo} on {env}: {row['seeds_solved']}/{row['seeds']} seeds solved at the end, "
                  f"{ever}/{row['seeds']} ever ≥ {SOLVED:g}, "
                  f"final avg100 {np.round(row['final_avg100'], 1).tolist()}, {row['wall_s']:.0f} s")
    if args.greedy:
        rows = _read_rows(out)
        by_key = _by_key(rows)
        for key in args.greedy:
            r = by_key.get(key)
            if r is None or not r.get("run_dir") or not pathlib.Path(r["run_dir"]).is_dir():
                raise SystemExit(f"--greedy {key}: no row with a run directory on disk in {out}")
            r["greedy"] = greedy(r["run_dir"], args.episodes)
            print(f"{key}: greedy success {np.round(r['greedy']['success_rate'], 2).tolist()}, "
                  f"mean return {np.round(r['greedy']['mean_return'], 1).tolist()}", flush=True)
        out.write_text(json.dumps({"runs": rows}, indent=1) + "\n")
    if args.windows is not None:
        pathlib.Path(args.windows).write_text(json.dumps({"rows": exact_finals(rows)}, indent=1) + "\n")
    out.with_suffix(".md").write_text(summary(rows))
    main_rows = [r for r in rows if r.get("label", r["algo"]) == r["algo"]]
    variants = pathlib.Path(args.plot).with_name(pathlib.Path(args.plot).stem + "_variants.png")
    wrote = [str(out), str(out.with_suffix(".md"))]
    if main_rows:  # a JSON of labelled variants only has no current-defaults figure
        plot(main_rows, pathlib.Path(args.plot))
        wrote.append(f"{args.plot} (current defaults)")
    if len(main_rows) < len(rows):
        plot([r for r in rows if r not in main_rows], variants)
        wrote.append(f"{variants} (labelled variants)")
    groups = draws(rows)
    if groups:
        draws_png = pathlib.Path(args.plot).with_name(pathlib.Path(args.plot).stem + "_draws.png")
        plot_draws(groups, draws_png)
        wrote.append(f"{draws_png} (draws of seeds)")
    if args.seed_lines:
        by_key = _by_key(rows)
        missing = [k for k in args.seed_lines if k not in by_key]
        if missing:
            raise SystemExit(f"--seed-lines: no row {', '.join(missing)} in {out}")
        seeds_png = pathlib.Path(args.plot).with_name(pathlib.Path(args.plot).stem + "_seeds.png")
        plot_seeds([by_key[k] for k in args.seed_lines], seeds_png)
        wrote.append(f"{seeds_png} (seed by seed)")
    print("wrote " + ", ".join(wrote))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
