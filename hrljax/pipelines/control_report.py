"""The control pipeline's intervals, verdicts, `result.md` and figures (`hrljax.pipelines.control`).

Intervals: the mean over seeds of each row's per-seed metric with its 95 % percentile-bootstrap
CI (`hrljax.eval.stats.interval`). Two rows are "separable" on a metric only where their
intervals do not overlap; a verdict says "not separable at n seeds" otherwise.
"""

from __future__ import annotations

import math
import pathlib

import numpy as np

from hrljax.eval.stats import interval

COLUMNS = (("rise_time", "rise 10–90 % [s]", 2), ("overshoot", "overshoot [%]", 1),
           ("settling_time", "settling 2 % [s]", 2), ("settled", "settled", 2),
           ("steady_state_error", "steady-state error", 3), ("iae", "IAE", 2), ("ise", "ISE", 1),
           ("tv_u", "TV(u)", 1))
"""(key, column title, digits) of the table."""


def intervals(per_seed: dict) -> dict:
    """`{row: {metric: interval}}` of `{row: {metric: [per-seed values]}}`."""
    return {row: {k: interval(v) for k, v in metrics.items()} for row, metrics in per_seed.items()}


def separable(a: dict, b: dict) -> bool:
    """Whether intervals `a` and `b` do not overlap."""
    return a["high"] < b["low"] or b["high"] < a["low"]


def _cmp(ci: dict, a: str, b: str, metric: str) -> str:
    """`a` against `b` on `metric`: 'lower', 'higher' or 'not separable at n seeds'."""
    x, y = ci[a][metric], ci[b][metric]
    if not (x["n"] and y["n"]):
        return "not measured (undefined in every scenario of a row)"
    if not separable(x, y):
        return f"not separable at {min(x['n'], y['n'])} seeds"
    return "lower" if x["mean"] < y["mean"] else "higher"


E1_ROWS = (("(400, 300)", "E1 hidden (400, 300)"), ("(128, 64)", "DDPG direct"), ("(64, 32)", "E1 hidden (64, 32)"))
"""(hidden sizes, row) of E1: the (128, 64) row is DDPG direct itself."""
E2_ROWS = (("default: polyak 0.995, lr 10⁻³", "DDPG direct"), ("polyak 0.99, lr 10⁻²", "E2 polyak 0.99, lr 10⁻²"))
"""(setting, row) of E2: the default is DDPG direct itself."""


def _verdict(comparison: str, held: str) -> str:
    """'held' where `comparison` is `held` ('lower' / 'higher'), 'not separable' where it ties,
    'refuted' otherwise."""
    if comparison.startswith("not"):
        return "not separable" if comparison.startswith("not separable") else "not measured"
    return "held" if comparison == held else "refuted"


def experiment_claims(ci: dict) -> list[dict]:
    """E1 and E2 with their verdicts on IAE (lower is better), for the rows present in `ci`."""
    out = []
    if "E1 hidden (400, 300)" in ci:
        c = _cmp(ci, "DDPG direct", "E1 hidden (400, 300)", "iae")
        out.append({"claim": "E1: hidden (128, 64) learns as well as the default (400, 300) (IAE)", "comparison": c,
                    "verdict": "held (not separable)" if c.startswith("not sep") else _verdict(c, "lower")})
    if "E1 hidden (64, 32)" in ci:
        c = _cmp(ci, "E1 hidden (64, 32)", "DDPG direct", "iae")
        out.append({"claim": "E1: hidden (64, 32) slightly worse than (128, 64) (IAE)", "comparison": c,
                    "verdict": _verdict(c, "higher")})
    if "E2 polyak 0.99, lr 10⁻²" in ci:
        c = _cmp(ci, "E2 polyak 0.99, lr 10⁻²", "DDPG direct", "iae")
        out.append({"claim": "E2: polyak 0.99 with learning rates 10⁻² fails on average (IAE against the default)",
                    "comparison": c, "verdict": _verdict(c, "higher")})
    return out


def check_claims(ci: dict) -> list[dict]:
    """The study's claims E3–E5 and the gradient tuning, each with its verdict from the intervals,
    then E1 and E2 where their rows are present (`experiment_claims`)."""
    e3_iae, e3_tv = _cmp(ci, "DDPG direct", "PID hand", "iae"), _cmp(ci, "DDPG direct", "PID hand", "tv_u")
    e4_tv = _cmp(ci, "DDPG Δu reward", "DDPG direct", "tv_u")
    e4_rise = _cmp(ci, "DDPG Δu reward", "PID hand", "rise_time")
    e5 = ("PID RL one-step", "DDPG direct", "DDPG output adjustment")
    e5_pairs = {f"{a} vs {b}": _cmp(ci, a, b, "iae") for i, a in enumerate(e5) for b in e5[i + 1:]}
    e5_best = min(e5, key=lambda r: ci[r]["iae"]["mean"])
    g_zn, g_hand = _cmp(ci, "PID gradient", "PID ZN", "iae"), _cmp(ci, "PID gradient", "PID hand", "iae")
    similar = all(v.startswith("not separable") for v in e5_pairs.values())
    return [
        {"claim": "E3: DDPG direct control tracks about as well as the PID (IAE against PID hand)",
         "comparison": e3_iae, "verdict": "held" if e3_iae.startswith("not") or e3_iae == "lower" else "refuted"},
        {"claim": "E3: DDPG's input oscillates far more than the PID's (TV(u) against PID hand)",
         "comparison": e3_tv, "verdict": "held" if e3_tv == "higher" else
         ("not separable" if e3_tv.startswith("not") else "refuted")},
        {"claim": "E4: the Δu-penalised reward (eq. 4.1) removes the input oscillation (TV(u) against DDPG direct)",
         "comparison": e4_tv, "verdict": "held" if e4_tv == "lower" else
         ("not separable" if e4_tv.startswith("not") else "refuted")},
        {"claim": "E4: with it the rise time stays good (rise time against PID hand)",
         "comparison": e4_rise, "verdict": "held" if e4_rise == "lower" or e4_rise.startswith("not sep") else
         ("refuted" if e4_rise == "higher" else "not measured")},
        {"claim": "E5: one-step PID tuning, direct control and output adjustment perform similarly (IAE)",
         "comparison": e5_pairs, "verdict": "held (not separable)" if similar else "refuted (separable pairs)"},
        {"claim": "E5: one-step PID tuning slightly best (lowest mean IAE of the three)",
         "comparison": f"lowest mean: {e5_best}",
         "verdict": "held (by the mean; see the pairs)" if e5_best == "PID RL one-step" else "refuted"},
        {"claim": "Gradient tuning (beyond the study) lowers IAE below Ziegler–Nichols and the hand gains",
         "comparison": {"vs PID ZN": g_zn, "vs PID hand": g_hand},
         "verdict": "held" if g_zn == "lower" and g_hand == "lower" else
         ("held against ZN only" if g_zn == "lower" else "refuted")},
    ] + experiment_claims(ci)


def _cell(ci: dict, digits: int) -> str:
    if not ci["n"] or not math.isfinite(ci["mean"]):
        return "–"
    return f"{ci['mean']:.{digits}f} [{ci['low']:.{digits}f}, {ci['high']:.{digits}f}]"


def markdown(res: dict) -> str:
    """`result.md`: provenance, the controller × metric table, gains, training cost, verdicts."""
    prov, meta, ci = res["provenance"], res["meta"], res["intervals"]
    lines = ["# Control study: DDPG against PID on the second-order plant (setpoint change)", "",
             f"Made by `{prov['command']}` at commit `{prov['commit']}`; CPU: {prov['cpu']}; "
             f"{meta.get('wall_s', float('nan')):.0f} s in all.", "",
             f"{meta['seeds']} seeds × {meta['episodes']} random `{meta['scenario']}` scenarios per seed (the same "
             f"for every controller), {meta['episode_length']} steps of {meta['dt']} s. Mean over seeds of the "
             "per-seed scenario mean, with its 95 % bootstrap CI: `mean [low, high]`. `settled`: the fraction "
             "of scenarios inside the 2 % band at the end (settling time averages over those).", "",
             "| controller | " + " | ".join(t for _, t, _ in COLUMNS) + " |", "|---|" + "---|" * len(COLUMNS)]
    for row, m in ci.items():
        lines.append(f"| {row} | " + " | ".join(_cell(m[k], d) for k, _, d in COLUMNS) + " |")
    lines += ["", f"Ziegler–Nichols on the sampled plant: K_u = {meta['ultimate_gain']:.3f}, "
              f"T_u = {meta['ultimate_period_s']:.3f} s.", "", "## Gains (K_p, K_i, K_d) per seed", ""]
    for row, g in res["gains"].items():
        lines.append(f"- {row}: " + "; ".join("(" + ", ".join(f"{x:.2f}" for x in s) + ")" for s in g))
    lines += ["", "## DDPG training", "", "| row | env | env steps per seed | wall-clock, all seeds [s] |",
              "|---|---|---|---|"]
    for row, t in res["training"].items():
        lines.append(f"| {row} | `{t['env']}` | {t['total_steps']:,} | {t['wall_s']:.0f} |")
    lines += _experiments_md(res)
    lines += ["", "## The study's claims", "", "| claim | comparison | verdict |", "|---|---|---|"]
    for c in res["claims"]:
        comp = c["comparison"] if isinstance(c["comparison"], str) else \
            "; ".join(f"{k}: {v}" for k, v in c["comparison"].items())
        lines.append(f"| {c['claim']} | {comp} | {c['verdict']} |")
    return "\n".join(lines) + "\n"


def _experiments_md(res: dict) -> list[str]:
    """The E1 and E2 section of `result.md` (empty without their rows)."""
    ci, training = res["intervals"], res["training"]
    rows = [("E1", s, r) for s, r in E1_ROWS] + [("E2", s, r) for s, r in E2_ROWS]
    if not any(r in ci and r != "DDPG direct" for _, _, r in rows):
        return []
    lines = ["", "## E1 (hidden sizes) and E2 (polyak, learning rates): DDPG direct control", "",
             "The reference of both is the DDPG direct row. `final return`: training episode return in the "
             "last of the 20 chunks.", "",
             "| experiment | setting | row | IAE | TV(u) | settled | final return | wall-clock [s] |",
             "|---|---|---|---|---|---|---|---|"]
    for e, setting, r in rows:
        if r in ci:
            m = ci[r]
            lines.append(f"| {e} | {setting} | {r} | {_cell(m['iae'], 2)} | {_cell(m['tv_u'], 1)} | "
                         f"{_cell(m['settled'], 2)} | {_cell(m['final_return'], 1)} | {training[r]['wall_s']:.0f} |")
    return lines


def _example(traces: dict) -> tuple[int, int]:
    """(seed, scenario) of the figure: seed 0's first scenario with its step between 2 and 6 s."""
    start = np.asarray(next(iter(traces.values()))["start"][0])
    hits = np.nonzero((start >= 20) & (start <= 60))[0]
    return 0, int(hits[0]) if hits.size else 0


def plot_responses(traces: dict, dt: float, path: pathlib.Path) -> pathlib.Path:
    """Step responses of every controller on one axis, u(t) beneath (one scenario, seed 0)."""
    import matplotlib  # lazy: only the figures need matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    seed, n = _example(traces)
    fig, (ax_y, ax_u) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    first = next(iter(traces.values()))
    t = dt * (1 + np.arange(np.asarray(first["y"]).shape[-1]))
    ax_y.plot(t, np.asarray(first["setpoint"][seed, n]), "k--", lw=1, label="setpoint")
    for label, tr in traces.items():
        ax_y.plot(t, np.asarray(tr["y"][seed, n]), lw=1.2, label=label)
        ax_u.plot(t, np.asarray(tr["u"][seed, n]), lw=1.0, label=label)
    ax_y.set_ylabel("y")
    ax_u.set_ylabel("u")
    ax_u.set_xlabel("t [s]")
    ax_y.legend(fontsize=7, ncol=2)
    ax_y.set_title("setpoint change, second-order plant (seed 0's agents, one scenario)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_training(training: dict, path: pathlib.Path) -> pathlib.Path:
    """Training episode return of each DDPG row, mean ± std over seeds, against env steps."""
    import matplotlib  # lazy: only the figures need matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(training), figsize=(3.2 * len(training), 3), squeeze=False)
    for ax, (row, t) in zip(axes[0], training.items()):
        r = np.array([[np.nan if v is None else v for v in s] for s in t["episode_return"]], float)
        x = t["chunk_steps"] * (1 + np.arange(r.shape[1]))
        mean, std = np.nanmean(r, 0), np.nanstd(r, 0)
        ax.plot(x, mean)
        ax.fill_between(x, mean - std, mean + std, alpha=0.3)
        ax.set_title(f"{row}\n({t['env']})", fontsize=8)
        ax.set_xlabel("env steps")
    axes[0][0].set_ylabel("training episode return")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_experiments(training: dict, path: pathlib.Path) -> pathlib.Path:
    """E1 and E2 training returns against env steps, mean ± std over seeds, each panel's rows on one
    axis (the study's Figs 4.1 and 4.2)."""
    import matplotlib  # lazy: only the figures need matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [(title, [(s, r) for s, r in rows if r in training]) for title, rows in
              (("E1: hidden sizes", E1_ROWS), ("E2: polyak and learning rates", E2_ROWS))]
    panels = [p for p in panels if len(p[1]) > 1]
    fig, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 3.6), squeeze=False)
    for ax, (title, rows) in zip(axes[0], panels):
        for setting, row in rows:
            t = training[row]
            r = np.array([[np.nan if v is None else v for v in s] for s in t["episode_return"]], float)
            x = t["chunk_steps"] * (1 + np.arange(r.shape[1]))
            mean, std = np.nanmean(r, 0), np.nanstd(r, 0)
            ax.plot(x, mean, label=setting)
            ax.fill_between(x, mean - std, mean + std, alpha=0.25)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("env steps")
        ax.legend(fontsize=7)
    axes[0][0].set_ylabel("training episode return")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
