"""The orchard study's report (`hrljax.pipelines.orchard`): the per-seed summary of a row's
episode metrics, the comparison table of `result.md`, the study's claim checked against the
table, and the training curves."""

from __future__ import annotations

import json
import math
import pathlib

import numpy as np

from hrljax.eval.plots import save_figure


def summarise(out: dict, wall_per_episode: float) -> dict:
    """Metrics [seeds, episodes] → per-seed means, then mean and std over seeds."""
    per_seed = {
        "return": out["return"].mean(1),
        "apples": out["picked"].mean(1),
        "collisions": out["collision"].mean(1),
        "human_collisions": out["human_collision"].mean(1),
        "base_travel_m": out["base_travel"].mean(1),
        "arm_path_m": out["arm_path"].mean(1),
        "steps": out["length"].mean(1),
        # NaN for a seed that picked nothing: its time per apple is undefined, not huge
        "steps_per_apple": np.where(out["picked"].sum(1) > 0,
                                    out["length"].sum(1) / np.maximum(out["picked"].sum(1), 1.0), np.nan),
    }
    rows = {k: {"mean": float(np.nanmean(v)) if np.isfinite(v).any() else math.nan,
                "std": float(np.nanstd(v)) if np.isfinite(v).any() else math.nan,
                "per_seed": [float(x) for x in v]} for k, v in per_seed.items()}
    rows["wall_s_per_episode"] = {"mean": wall_per_episode, "std": 0.0, "per_seed": []}
    return rows


COLUMNS = ("return", "apples", "collisions", "human_collisions", "base_travel_m", "arm_path_m", "steps_per_apple",
           "wall_s_per_episode")


def markdown(results: dict, meta: dict) -> str:
    """The comparison table."""
    lines = ["# Orchard harvesting: HDDPG, HPPO, DDPG, PPO, a hand-written rule and a random policy", "",
             f"{meta['seeds']} seeds × {meta['eval_episodes']} greedy episodes of up to {meta['episode_length']} "
             f"steps; mean ± std over seeds. Pipeline wall-clock {meta['wall_s']:.0f} s on {meta['cpus']} CPU cores"
             + (f" ({meta['code']['cpu']})." if "code" in meta else "."),
             ""]
    if meta.get("phase_s"):
        jobs = meta.get("config", {}).get("jobs", 1)
        side = (f"; {jobs} stages ran side by side, so these overlap and add up to more than the wall-clock, "
                "and `wall_s_per_episode`, which times an evaluation's compiled run, may include another "
                "stage's load" if jobs > 1 else "")
        lines += [f"Where the time went [s] (a finished stage found on disk costs ~0{side}): "
                  + ", ".join(f"{k} {v:.0f}" for k, v in meta["phase_s"].items()) + ".", ""]
    if meta.get("config"):
        c = meta["config"]
        lines += [f"Budgets, env steps: each worker {c['worker_steps']:,} on its own env; HDDPG and HPPO "
                  f"{c['manager_steps']:,} per seed on the full task, with the four trained workers behind them; "
                  f"flat DDPG and PPO {c['flat_steps']:,} per seed (fewer, to fit the 30-minute budget).", ""]
        if c.get("env_set"):
            lines += [f"The full task's env config differs from its defaults: `{' '.join(c['env_set'])}` "
                      "(the workers' envs keep theirs).", ""]
    lines += ["| agent | " + " | ".join(COLUMNS) + " |", "|---|" + "---|" * len(COLUMNS)]
    for name, row in results.items():
        cells = ["–" if not math.isfinite(row[c]["mean"]) else
                 f"{row[c]['mean']:.3f}" if c == "wall_s_per_episode" else f"{row[c]['mean']:.2f} ± {row[c]['std']:.2f}"
                 for c in COLUMNS]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", "`collisions` counts contacts that begin (one per contact, however long it lasts); "
              "`human_collisions` are those in which a walking human is touched (the humans keep to their "
              "paths and walk into a robot in their way)."]
    if "rule" in results:
        lines += ["", "`rule` is not a learner: `hrljax.envs.orchard.harvest_rule` switches the same four frozen "
                  "workers by hand (base reach until arrival, then arm reach; an avoid worker near an obstacle). "
                  "It shows what the workers allow, and is left out of the claim below."]
    claims = meta.get("claims", [])
    if claims:
        lines += ["", "## The orchard study's claim: HDDPG best in reward gain, travel distance and execution time", "",
                  "| measure | best | HDDPG | holds |", "|---|---|---|---|"]
        lines += [f"| {c['measure']} | {c['best']} ({c['best_value']:.2f}) | {c['hddpg']:.2f} | "
                  f"{'yes' if c['holds'] else 'no'} |" for c in claims]
    return "\n".join(lines) + "\n"


def check_claims(results: dict) -> list[dict]:
    """The orchard study's claim: HDDPG beats HPPO, PPO and DDPG in reward gain (return, higher), travel distance
    (base travel, lower) and execution time (steps per apple, lower)."""
    learned = {k: v for k, v in results.items() if k not in ("random", "rule")}
    out = []
    for measure, column, better in (("reward gain", "return", max), ("travel distance", "base_travel_m", min),
                                    ("execution time", "steps_per_apple", min)):
        finite = {k: v for k, v in learned.items() if math.isfinite(v[column]["mean"])}
        if "hddpg" not in finite:
            out.append({"measure": measure, "column": column, "best": "–", "best_value": math.nan,
                        "hddpg": math.nan, "holds": False})
            continue
        best = better(finite, key=lambda k: finite[k][column]["mean"])
        out.append({"measure": measure, "column": column, "best": best, "best_value": learned[best][column]["mean"],
                    "hddpg": learned["hddpg"][column]["mean"], "holds": best == "hddpg"})
    return out


def plot_curves(dirs: dict, path: pathlib.Path) -> pathlib.Path:
    """Training curves (mean over seeds of the chunk's episode return, from `metrics.jsonl`):
    one panel for the workers on their own envs, one for the four agents on the full task."""
    import matplotlib  # lazy: only the figures need matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for (env, algo), run_dir in dirs.items():
        rows = [json.loads(line) for line in (pathlib.Path(run_dir) / "metrics.jsonl").read_text().splitlines()]
        rows = [r for r in rows if r.get("episode_return") is not None and math.isfinite(r["episode_return"])]
        steps, ret = [r["steps"] for r in rows], [r["episode_return"] for r in rows]
        ax = axes[1] if env == "orchard" else axes[0]
        ax.plot(steps, ret, label=algo if env == "orchard" else env.removeprefix("orchard_"))
    axes[0].set(title="workers (DDPG, own env)", xlabel="env steps", ylabel="episode return")
    axes[1].set(title="full task (orchard)", xlabel="env steps per seed", ylabel="episode return (mean of seeds)")
    for ax in axes:
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    return save_figure(fig, path)
