"""The Panda study's report (`hrljax.pipelines.panda`): training progress read from a run's
`metrics.jsonl`, the tables of `result.md`, the study's finding checked against them, and the
training curves."""

from __future__ import annotations

import json
import math
import pathlib

from hrljax.eval.plots import save_figure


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
    import matplotlib  # lazy: only the figures need matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
