"""Is the base-avoiding worker W4 what lets the humans in? W4 trained where the humans walk, or
seeing them, alone and under HDDPG → ``benchmarks/orchard_avoid_worker.{json,md}``.

Half of HDDPG's collisions with walking humans begin while W4 drives (``experiments/orchard_collisions.py``).
W4's training env (``orchard_base_avoid``) starts the platform at the lane's lower end, x ∈ [0, 1] m,
where the humans never walk (they turn at x = 1); the full task's robot works inside the lane. This
script trains W4 four ways with the pipeline's W4 stage (:func:`hrljax.pipelines.orchard.stages`,
the same DDPG config and seed; ``end`` is the pipeline's W4 bit for bit):

* ``end`` — the default start; ``lane`` — ``avoid_start="lane"`` (x ∈ [1, 7.5] m, |y| ≤ 1 m, clear
  of every obstacle at reset);
* each with SPEC §5's 4 variables, or with ``observe_humans`` (the nearest human's position and
  velocity relative to the platform: 8 variables).

**Part 1** evaluates each W4 alone on both starts, on the same ``--episodes`` greedy episodes per
start (one key), beside a random policy and a platform that stands still.

**Part 2** (with ``--workers-dir RUNS``, a finished pipeline's runs) trains the pipeline's HDDPG
stage over RUNS's W1–W3 and the ``lane`` W4 (SPEC's variables, so the full task is unchanged), and
evaluates it and RUNS's own HDDPG (the same W1–W3, the ``end`` W4) on ``--draws`` paired draws of
the pipeline's protocol (5 seeds × 20 episodes; the table's key first, as
``experiments/orchard_eval_spread.py``).

    python -m experiments.orchard_avoid_worker --runs-dir SCRATCH [--workers-dir RUNS] [--draws 10]
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "orchard_avoid_worker.json"
VARIANTS = {"end": (), "lane": ("avoid_start=lane",), "end, humans": ("observe_humans=true",),
            "lane, humans": ("avoid_start=lane", "observe_humans=true")}
"""W4 variants: name → env overrides of ``orchard_base_avoid`` it is trained with."""
STARTS = ("end", "lane")
"""The two start distributions every W4 is evaluated on (``OrchardConfig.avoid_start``)."""
COLUMNS = ("collisions", "human_collisions", "return")
"""Part 1's columns: per 200-step episode."""
MANAGER_COLUMNS = ("return", "apples", "collisions", "human_collisions")
"""Part 2's columns (the table's)."""
W4_ENV = "orchard_base_avoid"


def w4_stage(runs_dir: str):
    """``(env, algo, seeds, agent config)`` of the pipeline's W4 stage."""
    from hrljax.pipelines import orchard

    return next(s for s in orchard.stages(orchard.PipelineConfig(runs_dir=runs_dir)) if s[0] == W4_ENV)


def episode_rows(out) -> dict:
    """Metrics [1, episodes] → mean and standard error over the episodes of each column."""
    import numpy as np

    cols = {"collisions": out["collision"], "human_collisions": out["human_collision"], "return": out["return"]}
    return {k: {"mean": float(np.mean(v)), "se": float(np.std(v) / np.sqrt(v.size))} for k, v in cols.items()}


def worker_alone(runs: dict, episodes: int, key: int = 7) -> dict:
    """Part 1: ``{variant: {start: row}}`` for each trained W4 and for ``random`` and ``still``."""
    import jax
    import jax.numpy as jnp

    import hrljax
    from hrljax.eval.runs import load_run, without_buffers
    from hrljax.pipelines.orchard import policy_episodes, random_policy, run_episodes

    k = jax.random.PRNGKey(key)
    results = {}
    for name, run_dir in runs.items():
        loaded = load_run(run_dir)
        state = without_buffers(loaded.state, batch_dims=1)
        humans = loaded.env.unwrapped.config.observe_humans
        results[name] = {}
        for start in STARTS:
            env = hrljax.make(W4_ENV, avoid_start=start, observe_humans=humans)
            results[name][start] = episode_rows(jax.device_get(run_episodes(loaded, episodes, env)(state, k)))
    for name, make_policy in (("random", random_policy), ("still", lambda env: lambda obs, kk: jnp.zeros(2))):
        results[name] = {}
        for start in STARTS:
            env = hrljax.make(W4_ENV, avoid_start=start)
            out = policy_episodes(env, make_policy(env), episodes)(k[None])
            results[name][start] = episode_rows(jax.device_get(out))
    return results


def lane_workers(runs_dir: pathlib.Path, workers_dir: pathlib.Path, lane_w4: pathlib.Path) -> pathlib.Path:
    """A workers folder of links: RUNS's W1–W3 and the ``lane`` W4's env folder."""
    from hrljax.envs.orchard.orchard import OrchardEnv

    folder = runs_dir / "lane_workers"
    folder.mkdir(parents=True, exist_ok=True)
    for spec in OrchardEnv("orchard").workers:
        target = lane_w4.parents[1] if spec.env == W4_ENV else (workers_dir / spec.env).resolve()
        link = folder / spec.env
        if link.is_symlink() and link.resolve() != target.resolve():
            link.unlink()
        if not link.exists():
            link.symlink_to(target, target_is_directory=True)
    return folder


def managers(runs_dir: pathlib.Path, workers_dir: pathlib.Path, lane_w4: pathlib.Path, draws: int,
             episodes: int, seeds: int) -> dict:
    """Part 2: ``{"hddpg (end W4)": [row per draw], "hddpg (lane W4)": [...]}`` and their train times."""
    from experiments.orchard_eval_spread import draw_keys, manager_rows
    from hrljax.eval.runs import find_runs, newest_checkpoint
    from hrljax.pipelines import orchard
    from hrljax.pipelines.stages import run_seconds, run_stage

    folder = lane_workers(runs_dir, workers_dir, lane_w4)
    cfg = orchard.PipelineConfig(runs_dir=str(folder), seeds=seeds, progress=False)
    stage = next(s for s in orchard.stages(cfg) if s[:2] == ("orchard", "hddpg"))
    lane_run = run_stage(str(folder), *stage, tag="avoid_worker")
    runs = {"hddpg (end W4)": find_runs(workers_dir, "orchard", ["hddpg"], finished=True)[0],
            "hddpg (lane W4)": lane_run}
    out = {"runs": {k: str(v) for k, v in runs.items()}, "train_s": {k: run_seconds(v) for k, v in runs.items()},
           "rows": {}}
    for name, run_dir in runs.items():
        out["rows"][name] = manager_rows(run_dir, draw_keys(draws), episodes, steps=[int(newest_checkpoint(run_dir)[0])])
        print(name, " ".join(f"{r['collisions']['mean']:.2f}" for r in out["rows"][name]), flush=True)
    return out


def markdown(result: dict) -> str:
    """Both parts as tables."""
    meta = result["meta"]
    lines = ["# W4 (base avoid) trained where the humans walk, or seeing them", "",
             f"Part 1: each W4 alone in `{W4_ENV}`, {meta['episodes']} greedy episodes of 200 steps per start "
             "(the same episodes for every row); mean ± standard error over episodes. `end`: the platform "
             "starts at the lane's end (the default, where the humans never walk); `lane`: inside the lane.", "",
             "| W4 trained | " + " | ".join(f"{c} ({s} start)" for s in STARTS for c in COLUMNS) + " |",
             "|---" * (1 + len(STARTS) * len(COLUMNS)) + "|"]
    for name, row in result["alone"].items():
        cells = [f"{row[s][c]['mean']:.3f} ± {row[s][c]['se']:.3f}" if c != "return" else
                 f"{row[s][c]['mean']:.1f} ± {row[s][c]['se']:.1f}" for s in STARTS for c in COLUMNS]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    if result.get("managers"):
        m = result["managers"]
        lines += ["", f"Part 2: HDDPG (the pipeline's stage) over the same W1–W3 and each W4, "
                  f"{meta['seeds']} seeds × {meta['manager_episodes']} greedy episodes per draw, "
                  f"{meta['draws']} paired draws (the table's key first); mean over draws, then the range.", "",
                  "| manager | " + " | ".join(MANAGER_COLUMNS) + " | collisions per draw | train s |",
                  "|---" * (len(MANAGER_COLUMNS) + 3) + "|"]
        for name, rows in m["rows"].items():
            means = [sum(r[c]["mean"] for r in rows) / len(rows) for c in MANAGER_COLUMNS]
            per = [r["collisions"]["mean"] for r in rows]
            lines.append(f"| {name} | " + " | ".join(f"{v:.2f}" for v in means)
                         + f" | {min(per):.2f}–{max(per):.2f} | {m['train_s'][name]:.0f} |")
        a, b = (m["rows"][k] for k in ("hddpg (end W4)", "hddpg (lane W4)"))
        fewer = sum(y["collisions"]["mean"] < x["collisions"]["mean"] for x, y in zip(a, b))
        lines += ["", f"The lane W4's HDDPG collided less than the end W4's on {fewer} of {len(a)} paired draws."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs-dir", required=True, help="where the W4 variants (and part 2's HDDPG) are trained")
    p.add_argument("--workers-dir", help="a finished pipeline's runs: enables part 2")
    p.add_argument("--episodes", type=int, default=320, help="part 1: episodes per W4 and start")
    p.add_argument("--draws", type=int, default=10, help="part 2: paired draws of episodes")
    p.add_argument("--manager-episodes", type=int, default=20, help="part 2: episodes per seed and draw")
    p.add_argument("--seeds", type=int, default=5, help="part 2: HDDPG seeds (the pipeline's 5)")
    p.add_argument("--out", default=str(OUT))
    args = p.parse_args(argv)
    for name in ("episodes", "draws", "manager_episodes", "seeds"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")

    from hrljax.io.cache import enable_compilation_cache
    from hrljax.pipelines.stages import run_seconds, run_stage

    enable_compilation_cache()
    t0 = time.perf_counter()
    runs_dir = pathlib.Path(args.runs_dir)
    w4 = {}
    for name, overrides in VARIANTS.items():
        folder = runs_dir / ("w4_" + name.replace(", ", "_"))
        w4[name] = run_stage(str(folder), *w4_stage(str(folder)), tag="avoid_worker", env_overrides=overrides)
    result = {"alone": worker_alone(w4, args.episodes)}
    print(json.dumps(result["alone"]), flush=True)
    if args.workers_dir:
        result["managers"] = managers(runs_dir, pathlib.Path(args.workers_dir), w4["lane"], args.draws,
                                      args.manager_episodes, args.seeds)
    result["meta"] = {"episodes": args.episodes, "draws": args.draws, "manager_episodes": args.manager_episodes,
                      "seeds": args.seeds, "w4_runs": {k: str(v) for k, v in w4.items()},
                      "w4_train_s": {k: run_seconds(v) for k, v in w4.items()}, "wall_s": time.perf_counter() - t0,
                      "command": "python -m experiments.orchard_avoid_worker "
                                 + " ".join(sys.argv[1:] if argv is None else argv)}
    out = pathlib.Path(args.out)
    out.write_text(json.dumps(result, indent=1) + "\n")
    out.with_suffix(".md").write_text(markdown(result))
    print(markdown(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
