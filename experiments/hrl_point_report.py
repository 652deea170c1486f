"""`experiments/hrl_point.py`'s rows read: the solved counts, the draws of seeds, the markdown
summary (`result.md`) and the figures (`curves*.png`). A row is one training run's record in
`benchmarks/hrl_point/result.json` (`hrl_point.run`); its `curve` lists, per chunk, the env
steps per seed, the wall-clock [s] and each seed's 100-episode average return (`avg100`)."""

from __future__ import annotations

import json
import pathlib

import numpy as np

SOLVED = 90.0
"""The dissertation's "solved": a seed's 100-episode average return at or above it."""


def first_solved(curve: list[dict], threshold: float = SOLVED) -> list[int | None]:
    """Per seed, the env steps at which its 100-episode average first reached `SOLVED`
    (None: never). The dissertation trains each model "until a set solution threshold" (its
    §4.1), so this is when its protocol would have stopped that seed; `seeds_solved` counts the
    seeds still at or above it at the end (or when every seed was at once)."""
    out: list[int | None] = [None] * len(curve[0]["avg100"])
    for point in curve:
        for s, a in enumerate(point["avg100"]):
            if out[s] is None and np.isfinite(a) and a >= threshold:
                out[s] = point["steps"]
    return out


def sets(row: dict) -> str:
    """`row`'s agent and env overrides as `--set` and `--env-set` words ("" for none)."""
    return " ".join([f"{k}={v}" for k, v in row.get("overrides", {}).items()] + list(row.get("env_overrides", [])))


def crossing(curve: list[dict], threshold: float = SOLVED) -> int | None:
    """The env steps of the first chunk at which every seed's 100-episode average was ≥ `SOLVED`
    at once, the script's stopping rule (None: never)."""
    for point in curve:
        if np.all(np.asarray(point["avg100"], float) >= threshold):  # NaN (no episode finished yet) is not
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
        out.append({"env": env, "algo": algo, "sets": sets(next(iter(by_draw.values()))), "draws": [
            {"draw": d, "label": r.get("label", r["algo"]), "curve": r["curve"], "budget": r["total_steps"],
             "trained": r["curve"][-1]["steps"], "crossed_at": crossing(r["curve"]),
             "solved_at_end": r["seeds_solved"], "seeds": r["seeds"],
             "greedy_success": r.get("greedy", {}).get("success_rate")}
            for d, r in sorted(by_draw.items())]})
    return out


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
        lines.append(f"| {r['env']} | {r.get('label', r['algo'])} | {sets(r) or '–'} | {steps:,} | "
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


def write_outputs(rows: list[dict], out: pathlib.Path, plot_path: pathlib.Path, seed_lines: list[str]) -> list[str]:
    """Writes `out`'s markdown summary beside it and every figure of `rows` beside `plot_path`
    (the current defaults, the labelled variants, the draws of seeds, and `seed_lines`'
    `ENV:LABEL` rows seed by seed); returns what was written (SystemExit names a missing row)."""
    out.with_suffix(".md").write_text(summary(rows))
    main_rows = [r for r in rows if r.get("label", r["algo"]) == r["algo"]]
    variants = plot_path.with_name(plot_path.stem + "_variants.png")
    wrote = [str(out), str(out.with_suffix(".md"))]
    if main_rows:  # a JSON of labelled variants only has no current-defaults figure
        plot(main_rows, plot_path)
        wrote.append(f"{plot_path} (current defaults)")
    if len(main_rows) < len(rows):
        plot([r for r in rows if r not in main_rows], variants)
        wrote.append(f"{variants} (labelled variants)")
    groups = draws(rows)
    if groups:
        draws_png = plot_path.with_name(plot_path.stem + "_draws.png")
        plot_draws(groups, draws_png)
        wrote.append(f"{draws_png} (draws of seeds)")
    if seed_lines:
        by_key = {f"{r['env']}:{r.get('label', r['algo'])}": r for r in rows}
        missing = [k for k in seed_lines if k not in by_key]
        if missing:
            raise SystemExit(f"--seed-lines: no row {', '.join(missing)} in {out}")
        seeds_png = plot_path.with_name(plot_path.stem + "_seeds.png")
        plot_seeds([by_key[k] for k in seed_lines], seeds_png)
        wrote.append(f"{seeds_png} (seed by seed)")
    return wrote
