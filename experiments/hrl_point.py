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
The table, the draws and the figures are drawn by `experiments/hrl_point_report.py`.

Each run is one `hrljax.runner.train` run, `<runs-dir>/<env>/<algo>/<time>/` (`config.json`,
`metrics.jsonl`, `tb/`, a checkpoint of the final state), so `make sweep` (`hrljax.eval.sweep`)
finds its seeds as five instances. The script's `Window` monitor adds each seed's 100-episode
average (`per_seed.avg100`) and the wall-clock (`wall_s`) to every chunk's `metrics.jsonl` row and
ends the run once every seed is solved; a row's curve is read back from those rows.
`--resume RUN_DIR --extend LABEL --total-steps N --label NEW` continues such a run in place
from its newest checkpoint to `N` steps per seed (its algo, env, env overrides, seeds and config
are read from the run directory) and writes row `NEW`: row `LABEL`'s curve followed by the new
chunks. A chunk does not depend on the step budget, so the result is bit for bit the run that
the longer budget would have made, without training its first part again. Each row names its
checkpoint (`checkpoint`), which `--greedy` and `--windows` load.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import pathlib
import tempfile
import time

import jax
import numpy as np

from experiments.hrl_point_report import (
    SOLVED,
    crossing,
    first_solved,
    write_outputs,
)
from hrljax.agents.common.acting import evaluate_trainer
from hrljax.agents.hrl.flat import field_default, with_overrides
from hrljax.agents.registry import agent
from hrljax.agents.runs import load_run, saved_configs, without_buffers
from hrljax.io.runs import run_progress
from hrljax.runner import RunConfig, train

ROOT = pathlib.Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "hrl_point" / "result.json"
PLOT = ROOT / "benchmarks" / "hrl_point" / "curves.png"
DEFAULT_ALGOS = ["hiro"]
"""What a run trains when `--algos` is not given (and `--envs` is, or no evaluation flag is)."""
DEFAULT_ENVS = ["point_maze"]
"""Where it trains when `--envs` is not given."""
RING = 100
"""Length of HIRO's own ring of finished episodes' returns (`HIROWorkerState.recent`)."""


TD3_POINT = dict(num_envs=16, chunk_steps=8_000, learning_starts=10_000, batch_size=64, buffer_size=100_000,
                 actor_lr=3e-4, critic_lr=1e-3, actor_hidden=(128, 128), critic_hidden=(128, 128),
                 exploration_noise=0.2, updates_per_step=4)
"""TD3's Point settings over its registered defaults (`experiments/point_maze_td3.py` trains them too)."""


def config_for(algo: str, total_steps: int, overrides: dict | None = None):
    """The run's config: the registered algorithm's config class at its defaults (TD3 with
    `TD3_POINT`), `total_steps` per seed, and `overrides` (field → value; a hierarchy's also
    `level.field`, `hrljax.agents.hrl.flat.with_overrides`) on top."""
    if algo == "td3":
        config = agent(algo)[0](total_steps=total_steps, **TD3_POINT)
        return dataclasses.replace(config, **(overrides or {}))
    # a hierarchy: `worker.critic_lr`-style names, or the flat config's names in their old meaning
    return with_overrides(agent(algo)[0], overrides or {}, total_steps=total_steps)


def parse_overrides(items: list[str], algo: str) -> dict:
    """`["critic_lr=1e-3", …]` (`--set`) → typed field values of `algo`'s config, a hierarchy's
    `level.field` names included (ValueError names a bad one)."""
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


def metrics_rows(run_dir: pathlib.Path) -> list[dict]:
    """The rows of a run's `metrics.jsonl` (none when it has no such file)."""
    path = run_dir / "metrics.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines()] if path.is_file() else []


def as_floats(values: list) -> list[float]:
    """A per-seed list as read back from JSON: null (a non-finite value) → NaN."""
    return [float("nan") if v is None else float(v) for v in values]


class Window:
    """The `Monitor` of a run (`hrljax.runner.Monitor`): after each chunk, each seed's average
    return over its last `window` finished episodes (`per_seed["avg100"]`) and the wall-clock so
    far (`wall_s` [s]) go into the chunk's `metrics.jsonl` row; it ends the run once every seed's
    average is ≥ `SOLVED` when `stop_when_solved`.

    The average is exact for a trainer that keeps a ring of its last 100 returns (HIRO's
    worker, `window_from_ring`); otherwise each chunk's mean return counts once per episode the
    chunk finished (`returns`, carried over on resume)."""

    def __init__(self, label: str, window: int, returns: list[list[float]], stop_when_solved: bool,
                 wall_before: float = 0.0):
        self.label, self.window, self.returns, self.stop_when_solved = label, window, returns, stop_when_solved
        self.t0 = time.perf_counter() - wall_before
        self.exact: bool | None = None

    def __call__(self, state, row: dict) -> bool:
        ring = window_from_ring(state, self.window) if self.window == RING else None
        self.exact = ring is not None
        if ring is None:
            per_seed = row["per_seed"]
            for s, (ended, ret) in enumerate(zip(per_seed["episodes"], per_seed["episode_return"])):
                if ended > 0 and np.isfinite(ret):
                    self.returns[s].extend([float(ret)] * int(ended))
        windows = ring if ring is not None else self.returns
        avg = [float(np.mean(r[-self.window:])) if r else float("nan") for r in windows]
        row["per_seed"]["avg100"] = avg
        row["wall_s"] = time.perf_counter() - self.t0
        print(f"{self.label} steps {int(row['steps']):,} {row['wall_s']:6.0f} s  "
              f"avg100 {' '.join(f'{a:6.1f}' for a in avg)}", flush=True)
        return self.stop_when_solved and all(np.isfinite(avg)) and min(avg) >= SOLVED


def _carried_window(run_dir: pathlib.Path, seeds: int, steps_done: int) -> tuple[list[list[float]], str]:
    """The chunk-means window a resumed run carries on with: every seed's chunk means up to
    `steps_done`, from its `metrics.jsonl` (or, in a run directory without per-seed rows, its
    `returns.json`), and where it came from."""
    rows = [r for r in metrics_rows(run_dir) if "per_seed" in r and r["steps"] <= steps_done]
    if rows:
        returns = [[] for _ in range(seeds)]
        for r in rows:
            for s, (ended, ret) in enumerate(zip(as_floats(r["per_seed"]["episodes"]), as_floats(r["per_seed"]["episode_return"]))):
                if ended > 0 and np.isfinite(ret):
                    returns[s].extend([ret] * int(ended))
        return returns, "metrics.jsonl"
    saved = run_dir / "returns.json"
    if saved.exists():
        return json.loads(saved.read_text())["returns"], "returns.json"
    return [[] for _ in range(seeds)], "nothing (an empty window)"


def _resumed(resume: pathlib.Path, total_steps: int, previous: dict | None):
    """`(RunConfig fields, agent config, start chunk, steps done)` of a run to continue to
    `total_steps` per seed; ValueError when `previous` (the row it extends) does not end where its
    checkpoint is, or when `total_steps` adds no chunk."""
    saved, config = saved_configs(resume)
    config = dataclasses.replace(config, total_steps=total_steps)
    start = run_progress(resume)[0]
    steps_done = start * config.chunk_steps
    curve = previous["curve"] if previous else []
    if curve and curve[-1]["steps"] != steps_done:
        raise ValueError(f"--resume {resume}: its checkpoint is at {steps_done:,} steps per seed, but the row "
                         f"it extends ends at {curve[-1]['steps']:,}")
    if start >= -(-total_steps // config.chunk_steps):
        raise ValueError(f"--resume {resume}: already at chunk {start}; --total-steps {total_steps:,} "
                         f"adds no chunk of {config.chunk_steps:,} steps")
    return saved, config, start, steps_done


def run(algo: str, env_name: str, seeds: int, total_steps: int, window: int = 100, overrides: dict | None = None,
        runs_dir: pathlib.Path | None = None, env_overrides: tuple[str, ...] = (),
        resume: pathlib.Path | None = None, previous: dict | None = None, stop_when_solved: bool = True,
        seed: int = 0) -> dict:
    """Trains `seeds` seeds of `algo` on `env_name` (its config changed by `env_overrides`,
    `"field=value"` strings as `make train`'s) as one `hrljax.runner.train` run under `runs_dir`
    (a scratch directory, deleted afterwards, when None) and returns its row, read from the run's
    `metrics.jsonl`. It stops after the first chunk at which every seed's average is
    ≥ `SOLVED` (the row's `solved_at`), unless `stop_when_solved` is False: then it
    trains to `total_steps`, so the row shows whether the seeds stay there. Seed i of the run
    starts from `split(PRNGKey(seed), seeds)[i]` (as `make train`'s `--seed`), so another
    `seed` is another draw of every seed.

    With `resume` (a run directory), the run's own algo, env, env overrides, seeds and config are
    used instead (`total_steps` replaced), and the run continues in place from its newest
    checkpoint; `previous` (its row) supplies the curve and wall-clock so far. Each row names the
    checkpoint it ended at (`checkpoint`), so a row a later resume extended still loads its own.
    """
    returns, resumed_from, start_steps, physics = [[] for _ in range(seeds)], None, 0, None
    if resume is not None:
        resume = pathlib.Path(resume)
        saved, config, start, start_steps = _resumed(resume, total_steps, previous)
        algo, env_name, seed, seeds = saved["algo"], saved["env"], saved.get("seed", 0), saved.get("num_seeds", 1)
        env_overrides, physics = tuple(saved.get("env_overrides", ())), saved.get("physics")
        overrides = _overrides_of(algo, config)
        returns, source = _carried_window(resume, seeds, start_steps)
        resumed_from = {"run_dir": str(resume), "chunk": start, "steps": start_steps,
                        "extends": previous.get("label") if previous else None,
                        "extends_window": previous.get("window", "chunk means") if previous else None}
    else:
        config = config_for(algo, total_steps, overrides)
    monitor = Window(f"{algo} {env_name}", window, returns, stop_when_solved, previous["wall_s"] if previous else 0.0)
    with tempfile.TemporaryDirectory() as scratch:
        run_config = RunConfig(env=env_name, algo=algo, seed=seed, num_seeds=seeds,
                               runs_dir=str(scratch if runs_dir is None else runs_dir),
                               resume=None if resume is None else str(resume),
                               checkpoint_every=-(-total_steps // config.chunk_steps), max_checkpoints=10,
                               eval_every=0, progress=False, env_overrides=tuple(env_overrides), physics=physics)
        run_dir = train(run_config, config, monitor=monitor)
        rows = [r for r in metrics_rows(run_dir) if r["steps"] > start_steps]
        checkpoint = run_progress(run_dir)[0]
    if resumed_from is not None:
        resumed_from["window_from"] = "the trainer's ring of the last 100 returns" if monitor.exact else source
    curve = list(previous["curve"]) if previous else []
    curve += [{"steps": int(r["steps"]), "wall_s": r["wall_s"], "avg100": as_floats(r["per_seed"]["avg100"])} for r in rows]
    solved_at = previous.get("solved_at") if previous else None
    crossed = crossing(curve, SOLVED)
    if solved_at is None and crossed is not None:
        solved_at = next({"steps": c["steps"], "wall_s": c["wall_s"]} for c in curve if c["steps"] == crossed)
    final = curve[-1]["avg100"]
    kept = runs_dir is not None or resume is not None
    return {"algo": algo, "env": env_name, "seeds": seeds, "seed": seed, "total_steps": total_steps, "solved_at": solved_at,
            "stop_when_solved": stop_when_solved,
            "resumed_from": resumed_from, "window": "exact" if monitor.exact else "chunk means",
            "overrides": {k: list(v) if isinstance(v, tuple) else v for k, v in (overrides or {}).items()},
            "env_overrides": list(env_overrides),
            "run_dir": str(run_dir) if kept else None, "checkpoint": checkpoint if kept else None,
            "seeds_solved": int(sum(a >= SOLVED for a in final if np.isfinite(a))), "final_avg100": final,
            "first_solved_steps": first_solved(curve, SOLVED), "wall_s": time.perf_counter() - monitor.t0, "curve": curve}


def exact_finals(rows: list[dict]) -> list[dict]:
    """For every row counted by chunk means whose run directory still exists and whose trainer
    keeps a ring (HIRO's), its final averages both ways: how far the old count was from the exact
    one (`--windows`)."""
    out = []
    for r in rows:
        d = r.get("run_dir")
        if r.get("window") == "exact" or not d or not pathlib.Path(d).is_dir():
            continue
        ring = window_from_ring(load_run(d, step=r.get("checkpoint")).state, RING)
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


def greedy(run_dir: str | pathlib.Path, episodes: int, seed: int = 0, step: int | None = None) -> dict:
    """Per trained seed of `run_dir`, the greedy policy (no exploration noise, no learning) on
    `episodes` fresh episodes: its success rate (the task ended the episode) and mean return.
    The training average mixes in exploration and a policy that changes as it learns; this is
    what the policy that training stopped with does. `step`: the checkpoint (a chunk) to load,
    a row's `checkpoint` (default: the newest)."""
    loaded = load_run(run_dir, step=step)
    keys = jax.random.split(jax.random.PRNGKey(seed), loaded.instances)
    one = functools.partial(evaluate_trainer, loaded.trainer, loaded.env, num_episodes=episodes)
    result = jax.jit(jax.vmap(one))(without_buffers(loaded.state, batch_dims=1), keys)
    return {"episodes": episodes, "seed": seed, "success_rate": np.asarray(result.success).mean(axis=1).tolist(),
            "mean_return": np.asarray(result.returns).mean(axis=1).tolist()}


def _read_rows(out: pathlib.Path) -> list[dict]:
    """The rows of `out` (`hrl_point.json`), or none when it does not exist yet."""
    return json.loads(out.read_text())["runs"] if out.exists() else []


def _by_key(rows: list[dict]) -> dict[str, dict]:
    """Rows by `ENV:LABEL`, as `--greedy` and `--seed-lines` name them."""
    return {f"{r['env']}:{r.get('label', r['algo'])}": r for r in rows}


def _parser() -> argparse.ArgumentParser:
    """The command line (`--help`)."""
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
    return p


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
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
            r["greedy"] = greedy(r["run_dir"], args.episodes, step=r.get("checkpoint"))
            print(f"{key}: greedy success {np.round(r['greedy']['success_rate'], 2).tolist()}, "
                  f"mean return {np.round(r['greedy']['mean_return'], 1).tolist()}", flush=True)
        out.write_text(json.dumps({"runs": rows}, indent=1) + "\n")
    if args.windows is not None:
        pathlib.Path(args.windows).write_text(json.dumps({"rows": exact_finals(rows)}, indent=1) + "\n")
    wrote = write_outputs(rows, out, pathlib.Path(args.plot), args.seed_lines)
    print("wrote " + ", ".join(wrote))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
