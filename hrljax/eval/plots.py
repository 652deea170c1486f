"""Sweep figures in the layout of the HRL adversarial study's Figures 4.2–4.7: one panel per environment (and per
attacked level for FGSM), one line per agent, the mean over trained instances with ±1 std
shaded. Input: the tidy rows of `hrljax.eval.sweep.sweep`.

=======================  ==================================================  ===========
file                     what                                                 the HRL adversarial study
=======================  ==================================================  ===========
`noise.png`            random noise (type 1: both levels, one draw)          Fig. 4.2
`fgsm_untargeted.png`  non-targeted FGSM from the manager / the worker       Fig. 4.3
`fgsm_targeted.png`    targeted FGSM (towards a zero goal or action)         Fig. 4.4
`scale.png`            scale s at test time (trained at 4)                   Fig. 4.5
`start_range.png`      start range d at test time (trained at 0.1)           Fig. 4.6
`dependency.png`       noise types 1–4 per hierarchical agent                Fig. 4.7
=======================  ==================================================  ===========

Flat agents (level `agent`) appear in both FGSM rows as the baseline, as TD3 does in the
dissertation.
"""

from __future__ import annotations

import pathlib
from collections import defaultdict
from collections.abc import Callable, Iterable

import numpy as np

YLABEL = "mean return (100 episodes)"


def _mean_std(rows: Iterable[dict]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x values, mean and std over instances of `mean_return` at each x."""
    by_x: dict[float, list[float]] = defaultdict(list)
    for r in rows:
        by_x[r["value"]].append(r["mean_return"])
    xs = np.array(sorted(by_x))
    return xs, np.array([np.mean(by_x[x]) for x in xs]), np.array([np.std(by_x[x]) for x in xs])


def _lines(ax, rows: list[dict], label: Callable[[dict], str]) -> None:
    groups: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        groups[label(r)].append(r)
    for name in sorted(groups):
        xs, mean, std = _mean_std(groups[name])
        ax.plot(xs, mean, marker=".", label=name)
        ax.fill_between(xs, mean - std, mean + std, alpha=0.2)


def _grid(n_rows: int, n_cols: int):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(n_rows, n_cols, figsize=(4.6 * n_cols, 3.4 * n_rows), squeeze=False)
    return plt, fig, axes


def save_figure(fig, path: str | pathlib.Path, dpi: int = 120) -> pathlib.Path:
    """Lays out a matplotlib `fig`, writes it to `path` (its folder made if missing) and
    closes it; returns the path. Every figure of hrljax and `experiments/` is saved here."""
    import matplotlib.pyplot as plt

    path = pathlib.Path(path)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def _by_env(rows: list[dict], select: Callable[[dict], bool], xlabel: str, title: str,
            path: pathlib.Path) -> pathlib.Path | None:
    chosen = [r for r in rows if select(r)]
    if not chosen:
        return None
    envs = sorted({r["env"] for r in chosen})
    plt, fig, axes = _grid(1, len(envs))
    for ax, env in zip(axes[0], envs):
        _lines(ax, [r for r in chosen if r["env"] == env], lambda r: r["agent"])
        ax.set(title=f"{env}: {title}", xlabel=xlabel, ylabel=YLABEL)
        ax.legend(fontsize=7)
    return save_figure(fig, path, dpi=110)


def _fgsm(rows: list[dict], attack: str, path: pathlib.Path) -> pathlib.Path | None:
    chosen = [r for r in rows if r["attack"] == attack]
    if not chosen:
        return None
    envs = sorted({r["env"] for r in chosen})
    levels = [lv for lv in ("manager", "worker") if any(r["level"] == lv for r in chosen)] or ["agent"]
    plt, fig, axes = _grid(len(levels), len(envs))
    for i, level in enumerate(levels):
        for ax, env in zip(axes[i], envs):
            _lines(ax, [r for r in chosen if r["env"] == env and r["level"] in (level, "agent")],
                   lambda r: r["agent"])
            ax.set(title=f"{env}: {attack.replace('_', ' ')} from {level}", xlabel="ε", ylabel=YLABEL)
            ax.legend(fontsize=7)
    return save_figure(fig, path, dpi=110)


def _dependency(rows: list[dict], path: pathlib.Path) -> pathlib.Path | None:
    chosen = [r for r in rows if r["attack"] == "noise" and r["type"] is not None]
    if not chosen:
        return None
    envs = sorted({r["env"] for r in chosen})
    agents = sorted({r["agent"] for r in chosen})
    plt, fig, axes = _grid(len(envs), len(agents))
    for i, env in enumerate(envs):
        for ax, name in zip(axes[i], agents):
            _lines(ax, [r for r in chosen if r["env"] == env and r["agent"] == name],
                   lambda r: f"type {r['type']} ({r['level']})")
            ax.set(title=f"{env}: {name}", xlabel="ε", ylabel=YLABEL)
            ax.legend(fontsize=7)
    return save_figure(fig, path, dpi=110)


def plot_sweep(rows: list[dict], out_dir: str | pathlib.Path) -> list[pathlib.Path]:
    """Draws every figure the rows allow into `out_dir` (module docstring); returns the paths."""
    out_dir = pathlib.Path(out_dir)
    paths = [
        _by_env(rows, lambda r: r["attack"] == "noise" and r["type"] in (None, 1), "ε", "random noise",
                out_dir / "noise.png"),
        _fgsm(rows, "fgsm_untargeted", out_dir / "fgsm_untargeted.png"),
        _fgsm(rows, "fgsm_targeted", out_dir / "fgsm_targeted.png"),
        _by_env(rows, lambda r: r["attack"] == "scale", "scale s", "scale", out_dir / "scale.png"),
        _by_env(rows, lambda r: r["attack"] == "start_range", "start range d", "start range",
                out_dir / "start_range.png"),
        _dependency(rows, out_dir / "dependency.png"),
    ]
    return [p for p in paths if p is not None]
