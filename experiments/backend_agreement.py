"""Do the two physics backends agree on trained policies? → `benchmarks/backends/result.json`, `result.md`.

HIRO (its registered defaults) is trained on PointMaze with `--seeds` seeds on each backend
(`mjx`, then `c`) through `hrljax.runner.train`, the one training path, back to back on this
machine; the wall-clock of each run (compile included) is recorded. Every trained seed's greedy
policy is then evaluated for `--episodes` episodes on BOTH backends (the same keys), so each
(trained on, evaluated on) pair gives one mean return and success rate per seed. Reported: the
mean over seeds with its 95 % bootstrap CI (`hrljax.eval.stats.interval`), and per trained
backend the paired difference (evaluated on `c` − on `mjx`, seed by seed) with its CI. PointMaze
has contacts (the point slides along the maze walls), so the backends' trajectories part after
the first steps and only the statistics can agree.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import shutil
import time

import jax
import numpy as np

import hrljax
from experiments.report import cell, with_provenance
from hrljax.agents.common.acting import evaluate_trainer
from hrljax.agents.registry import agent
from hrljax.agents.runs import load_run
from hrljax.eval.stats import interval
from hrljax.runner import RunConfig, train

ROOT = pathlib.Path(__file__).resolve().parents[1]
BACKENDS = ("mjx", "c")


def train_on(physics: str, args) -> tuple[pathlib.Path, float]:
    """One `--seeds`-seed HIRO run on `physics`; returns its directory and wall-clock [s]."""
    runs_dir = pathlib.Path(args.runs_dir) / physics
    shutil.rmtree(runs_dir, ignore_errors=True)
    config_cls, _ = agent("hiro")
    run = RunConfig(env=args.env, algo="hiro", num_seeds=args.seeds, runs_dir=str(runs_dir), physics=physics,
                    eval_every=0, progress=args.progress)
    t0 = time.perf_counter()
    run_dir = train(run, config_cls(total_steps=args.total_steps), log=lambda msg: None)
    return run_dir, time.perf_counter() - t0


def evaluate_on(run_dir: pathlib.Path, physics: str, episodes: int) -> dict[str, list[float]]:
    """Per seed of the run: mean greedy return and success rate over `episodes` on `physics`."""
    loaded = load_run(run_dir)
    env = hrljax.make(loaded.env_name, physics=physics)
    trainer = agent(loaded.algo)[1](loaded.config, env)
    n = jax.tree.leaves(loaded.state)[0].shape[0]
    keys = jax.random.split(jax.random.PRNGKey(123), n)  # the same keys on both backends
    result = jax.jit(jax.vmap(lambda s, k: evaluate_trainer(trainer, env, s, k, episodes)))(loaded.state, keys)
    return {"return": np.asarray(result.returns).mean(1).tolist(), "success": np.asarray(result.success).mean(1).tolist()}


def summarise(runs: dict) -> dict:
    """Intervals per (trained, evaluated) pair and the paired c − mjx differences per trained backend."""
    out = {}
    for trained, row in runs.items():
        ev = row["evaluated"]
        out[trained] = {f"on_{b}": {k: interval(ev[b][k]) for k in ("return", "success")} for b in BACKENDS}
        out[trained]["c_minus_mjx"] = {k: interval(np.subtract(ev["c"][k], ev["mjx"][k]).tolist())
                                       for k in ("return", "success")}
    return out


def markdown(result: dict) -> str:
    """The result as a table, with its provenance."""
    prov = result["provenance"]
    versions = prov["versions"]
    stack = ", ".join(f"{k} {v}" for k, v in versions.items()) if isinstance(versions, dict) else versions
    lines = ["# Trained policies on both physics backends (HIRO, PointMaze)", "",
             f"Made by `{prov['command']}` at commit `{prov['commit']}`; CPU: {prov['cpu']}; {stack}. "
             f"{result['seeds']} seeds, {result['total_steps']:,} steps each, {result['episodes']} greedy episodes per "
             "seed and backend; mean over seeds [95 % bootstrap CI].", "",
             "| trained on | wall-clock [s] | return on mjx | return on c | c − mjx (paired) | success on mjx | success on c |",
             "|---|---|---|---|---|---|---|"]
    for trained, s in result["summary"].items():
        lines.append(f"| {trained} | {result['runs'][trained]['wall_s']:.0f} | {cell(s['on_mjx']['return'])} | "
                     f"{cell(s['on_c']['return'])} | {cell(s['c_minus_mjx']['return'])} | "
                     f"{cell(s['on_mjx']['success'], 100, 1)} % | {cell(s['on_c']['success'], 100, 1)} % |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="point_maze")
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--total-steps", type=int, default=600_000)
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--runs-dir", default="runs/backend_agreement")
    p.add_argument("--progress", action="store_true")
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "backends"))
    args = p.parse_args(argv)
    result = with_provenance("experiments.backend_agreement", {
        "env": args.env, "seeds": args.seeds, "total_steps": args.total_steps, "episodes": args.episodes, "runs": {}})
    for physics in BACKENDS:
        run_dir, wall = train_on(physics, args)
        result["runs"][physics] = {"run_dir": str(run_dir), "wall_s": wall}
        print(f"trained on {physics}: {wall:.0f} s")
    for row in result["runs"].values():
        row["evaluated"] = {b: evaluate_on(pathlib.Path(row["run_dir"]), b, args.episodes) for b in BACKENDS}
    result["summary"] = summarise(result["runs"])
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "result.json").write_text(json.dumps(result, indent=2) + "\n")
    (out / "result.md").write_text(markdown(result))
    print(markdown(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
