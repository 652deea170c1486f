"""How much the orchard table's HDDPG, HPPO and random rows move with the checkpoint and the episodes.

The table (``make train ENV=orchard``) evaluates each manager's last checkpoint on one draw of
episodes (``EVAL_KEY``: 5 seeds × 20 episodes). This script evaluates every checkpoint the
pipeline kept of HDDPG and HPPO (chunks 60, 70, 75 of the default budget: 240k, 280k and 300k env
steps per seed) and the random policy, each on ``--draws`` draws of episodes: the table's key
first, then keys 1, 2, …. A manager's checkpoint at chunk n is exactly the run that a budget of
n chunks would have ended with (nothing in HDDPG's or HPPO's training depends on ``total_steps``).

``python -m experiments.orchard_eval_spread --runs-dir RUNS`` (RUNS: a finished pipeline's runs
directory) → ``benchmarks/orchard_eval_spread.{json,md}`` and ``benchmarks/plots/orchard_eval_spread.png``
(``--plot-only`` redraws the figure and the table from the JSON). One program is compiled per agent
and reused for every checkpoint and draw.
"""

from __future__ import annotations

import argparse
import json
import pathlib

import jax
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
COLUMNS = ("return", "apples", "collisions", "human_collisions")
"""Table columns reported per evaluation."""


def draw_keys(draws: int) -> list[int]:
    """The evaluation keys: the pipeline's own first, then 1, 2, …"""
    from hrljax.pipelines.orchard import EVAL_KEY

    return [EVAL_KEY] + list(range(1, draws))


def trained_with(run_dir: pathlib.Path) -> dict:
    """What a run was trained with, from its ``config.json``: its env overrides (``KEY=VALUE``), env
    steps per seed, and the CPUs its code entries name (:func:`hrljax.io.logging.code_fingerprint`;
    none for runs saved before it was recorded). The markdown names them, so a table of a
    variant says which one."""
    saved = json.loads((pathlib.Path(run_dir) / "config.json").read_text())
    code = saved.get("code") if isinstance(saved.get("code"), list) else []
    return {"env_overrides": list(saved.get("run", {}).get("env_overrides", [])),
            "total_steps": saved.get("agent", {}).get("total_steps"),
            "cpu": sorted({entry["cpu"] for entry in code if entry.get("cpu")})}


def manager_rows(run_dir: pathlib.Path, keys: list[int], episodes: int, steps: list[int] | None = None) -> list[dict]:
    """One row per (kept checkpoint, key) of a trained run: the table's summaries. ``steps``: the
    checkpoints to evaluate (default: every kept one)."""
    from hrljax.eval.runs import load_run, without_buffers
    from hrljax.io.checkpoint import Checkpointer
    from hrljax.pipelines.orchard import run_episodes, summarise

    ckpt = Checkpointer(run_dir / "checkpoints")
    steps = ckpt.steps() if steps is None else steps
    ckpt.close()
    rows, run = [], None
    for step in steps:
        loaded = load_run(run_dir, step=step)
        state = without_buffers(loaded.state, batch_dims=1)
        if run is None:  # the same structure at every step: one program
            run = run_episodes(loaded, episodes)
        for key in keys:
            out = jax.device_get(run(state, jax.random.PRNGKey(key)))
            rows.append({"chunk": step, "key": key, **table_cells(summarise(out, float("nan")))})
    return rows


def random_rows(seeds: int, keys: list[int], episodes: int) -> list[dict]:
    """The random row of the table, on each key."""
    import hrljax
    from hrljax.pipelines.orchard import policy_episodes, random_policy, summarise

    env = hrljax.make("orchard")
    run = policy_episodes(env, random_policy(env), episodes)
    return [{"chunk": None, "key": key, **table_cells(summarise(
        jax.device_get(run(jax.random.split(jax.random.PRNGKey(key), seeds))), float("nan")))} for key in keys]


def table_cells(summary: dict) -> dict:
    """The :data:`COLUMNS` of one ``summarise`` result: mean, std and per-seed values."""
    return {c: {k: summary[c][k] for k in ("mean", "std", "per_seed")} for c in COLUMNS}


def spread(rows: list[dict]) -> dict:
    """Per column: the smallest, largest and mean of the rows' means."""
    return {c: {"min": float(np.min([r[c]["mean"] for r in rows])), "max": float(np.max([r[c]["mean"] for r in rows])),
                "mean": float(np.mean([r[c]["mean"] for r in rows]))} for c in COLUMNS}


def paired(rows: dict) -> dict:
    """Per manager and kept chunk, against the random policy on the same draws (the same key
    gives every agent the same episodes): the mean over draws of each column, the mean, smallest
    and largest per-draw difference (agent − random), and in how many draws the agent collided
    less often than random."""
    random = {r["key"]: r for r in rows["random"]}
    out = {}
    for agent, agent_rows in rows.items():
        if agent == "random":
            continue
        for chunk in sorted({r["chunk"] for r in agent_rows}):
            at = [r for r in agent_rows if r["chunk"] == chunk]
            diff = {c: [r[c]["mean"] - random[r["key"]][c]["mean"] for r in at] for c in COLUMNS}
            out[f"{agent}@{chunk}"] = {
                "draws": len(at),
                "mean": {c: float(np.mean([r[c]["mean"] for r in at])) for c in COLUMNS},
                "random_mean": {c: float(np.mean([random[r["key"]][c]["mean"] for r in at])) for c in COLUMNS},
                "minus_random": {c: {"mean": float(np.mean(d)), "min": float(np.min(d)), "max": float(np.max(d))}
                                 for c, d in diff.items()},
                "draws_fewer_collisions_than_random": int(sum(d < 0 for d in diff["collisions"])),
            }
    return out


def markdown(result: dict) -> str:
    """The rows and the spreads, as tables."""
    lines = ["# The orchard table's rows across kept checkpoints and episode draws", "",
             f"`{result['command']}`: {result['seeds']} seeds × {result['episodes']} greedy episodes per draw; "
             f"key {result['keys'][0]} is the table's. A chunk is 4,000 env steps per seed.", ""]
    notes = [f"- {agent}: trained with env overrides {' '.join(t['env_overrides']) or 'none (the registered env)'}, "
             f"{t['total_steps']:,} env steps per seed, on {' / '.join(t['cpu']) or 'an unrecorded CPU'}"
             for agent, t in result.get("trained", {}).items()]
    notes += [f"- evaluated on {result['cpu']}"] if "cpu" in result else []
    lines += notes + ([""] if notes else []) + [
             "| agent | chunk | key | " + " | ".join(COLUMNS) + " |", "|---|---|---|" + "---|" * len(COLUMNS)]
    for agent, rows in result["rows"].items():
        for r in rows:
            cells = [f"{r[c]['mean']:.2f} ± {r[c]['std']:.2f}" for c in COLUMNS]
            lines.append(f"| {agent} | {r['chunk'] if r['chunk'] is not None else '–'} | {r['key']} | "
                         + " | ".join(cells) + " |")
    lines += ["", "Spread of the rows' means (min – max, mean):", "",
              "| agent | " + " | ".join(COLUMNS) + " |", "|---|" + "---|" * len(COLUMNS)]
    for agent, s in result["spread"].items():
        lines.append(f"| {agent} | " + " | ".join(f"{s[c]['min']:.2f} – {s[c]['max']:.2f} ({s[c]['mean']:.2f})"
                                                  for c in COLUMNS) + " |")
    lines += ["", "Against random on the same draws (mean over draws; agent − random: mean [min, max]; "
              "draws in which the agent collided less often):", "",
              "| agent@chunk | collisions | random's | − random | human_collisions − random | apples | "
              "fewer collisions |", "|---|---|---|---|---|---|---|"]
    for name, p in result["paired"].items():
        d, h = p["minus_random"]["collisions"], p["minus_random"]["human_collisions"]
        lines.append(f"| {name} | {p['mean']['collisions']:.2f} | {p['random_mean']['collisions']:.2f} | "
                     f"{d['mean']:+.2f} [{d['min']:+.2f}, {d['max']:+.2f}] | {h['mean']:+.2f} [{h['min']:+.2f}, "
                     f"{h['max']:+.2f}] | {p['mean']['apples']:.2f} | {p['draws_fewer_collisions_than_random']}/"
                     f"{p['draws']} |")
    return "\n".join(lines) + "\n"


def plot(result: dict, path: pathlib.Path) -> pathlib.Path:
    """Collisions per episode on each draw: every kept checkpoint of each manager and random, the
    draws on the x axis (the table's first), so a paired comparison reads down each column."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hrljax.eval.plots import save_figure

    keys = result["keys"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), sharey=True)
    for ax, column in zip(axes, ("collisions", "human_collisions")):
        for agent, rows in result["rows"].items():
            chunks = sorted({r["chunk"] for r in rows}, key=lambda c: -1 if c is None else c)
            for j, chunk in enumerate(chunks):
                at = {r["key"]: r[column]["mean"] for r in rows if r["chunk"] == chunk}
                style = dict(color="black", marker="s", lw=1.5) if agent == "random" else dict(
                    color="tab:blue" if agent == "hddpg" else "tab:orange", marker="o", lw=0.8,
                    alpha=0.4 + 0.6 * (j + 1) / len(chunks))
                label = agent if chunk is None else f"{agent} chunk {chunk}"
                ax.plot(range(len(keys)), [at[k] for k in keys], label=label, ms=4, **style)
        ax.set_xticks(range(len(keys)), [f"{k}*" if i == 0 else str(k) for i, k in enumerate(keys)], fontsize=7)
        ax.set(xlabel="episode draw (key; * the table's)", title=column.replace("_", " ") + " per episode")
    axes[0].set_ylabel(f"mean over {result['seeds']} seeds × {result['episodes']} episodes")
    axes[1].legend(fontsize=7, ncol=2)
    return save_figure(fig, path)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs-dir", help="a finished orchard pipeline's runs directory (required unless --plot-only)")
    parser.add_argument("--draws", type=int, default=3, help="episode draws (keys) per checkpoint; the first is the table's")
    parser.add_argument("--episodes", type=int, default=20, help="greedy episodes per seed and draw (the pipeline's 20)")
    parser.add_argument("--agents", nargs="*", default=["hddpg", "hppo"], help="trained rows to evaluate")
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "orchard_eval_spread"),
                        help="output path without suffix (.json and .md are written)")
    parser.add_argument("--plot", default=str(ROOT / "benchmarks" / "plots" / "orchard_eval_spread.png"),
                        help="the figure written")
    parser.add_argument("--plot-only", action="store_true", help="redraw the figure and the table from --out's JSON")
    args = parser.parse_args(argv)
    out = pathlib.Path(args.out)
    if args.plot_only:
        result = json.loads(out.with_suffix(".json").read_text())
        out.with_suffix(".md").write_text(markdown(result))
        print(plot(result, pathlib.Path(args.plot)))
        return 0
    if args.runs_dir is None:
        parser.error("--runs-dir is required (or --plot-only)")
    if args.draws < 1 or args.episodes < 1:
        parser.error(f"--draws {args.draws} --episodes {args.episodes}: expected integers >= 1")
    from hrljax.eval.runs import find_runs
    from hrljax.io.cache import enable_compilation_cache

    enable_compilation_cache()
    try:
        runs = {p.parent.name: p for p in find_runs(args.runs_dir, "orchard", args.agents, finished=True)}
    except ValueError as err:
        parser.error(f"--runs-dir {args.runs_dir}: {err}")
    keys = draw_keys(args.draws)
    rows = {agent: manager_rows(runs[agent], keys, args.episodes) for agent in args.agents}
    seeds = len(rows[args.agents[0]][0]["collisions"]["per_seed"]) if args.agents else 5
    rows["random"] = random_rows(seeds, keys, args.episodes)
    command = "python -m experiments.orchard_eval_spread --runs-dir RUNS" + (
        f" --draws {args.draws}" if args.draws != 3 else "") + (
        f" --agents {' '.join(args.agents)}" if args.agents != ["hddpg", "hppo"] else "")
    from hrljax.runtime import host_cpu

    result = {"command": command, "runs": {a: str(p) for a, p in runs.items()},
              "trained": {a: trained_with(p) for a, p in runs.items()}, "cpu": host_cpu(), "seeds": seeds,
              "episodes": args.episodes, "keys": keys, "rows": rows,
              "spread": {agent: spread(r) for agent, r in rows.items()}, "paired": paired(rows)}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(result, indent=1) + "\n")
    out.with_suffix(".md").write_text(markdown(result))
    print(markdown(result))
    print(plot(result, pathlib.Path(args.plot)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
