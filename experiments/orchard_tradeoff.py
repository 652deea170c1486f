"""Apples against collisions on the orchard: how far can avoiding go before harvesting stops?
→ ``benchmarks/orchard_tradeoff.{json,md}`` and ``benchmarks/plots/orchard_tradeoff.png``.

Issue 6 asks HDDPG to pick more apples *with fewer collisions* than a random policy by a wide
margin. Most of the robot's collisions are walking humans meeting it in the lane it harvests, so
fewer collisions cost harvesting time. This measures that trade-off with policies that need no
training, over the same frozen workers the managers choose among:

* ``rule c`` — :func:`~hrljax.envs.orchard.harvest_rule` with ``base_clearance = c`` [m]: the
  base-avoid worker W4 drives whenever the nearest obstacle is closer than ``c`` to a platform
  that has not arrived (``c = 0.3`` is the pipeline's ``rule`` row; ``c = 0`` never avoids with
  the base);
* ``human rule d`` — the same rule (``c = 0.3``), overridden by W4 whenever the nearest walking
  human is closing on the platform and its clearance to it is below ``d`` [m]
  (:func:`human_rule`). It reads the human's position and velocity, so it runs on the full task
  with ``observe_humans`` (the same dynamics and episodes; the workers' blocks are unchanged).
  It asks whether the frozen W4 keeps clear of humans when it is switched on early enough;
* ``still`` — every command 0; ``only base_avoid`` — W4 drives all the time.

Every policy is evaluated exactly as the pipeline evaluates its rows
(:func:`hrljax.pipelines.orchard.evaluate_policy`: ``--seeds`` groups of ``--episodes`` episodes
from :data:`~hrljax.pipelines.orchard.EVAL_KEY`, the default full task), so the trained agents'
rows of ``--tables`` (``benchmarks/orchard.json`` and its variants) are drawn into the same
figure as points with ±1 std over seeds (:func:`table_rows`: not the rule, random once, and not
the flat baselines of a table that trained them only as placeholders).

    python -m experiments.orchard_tradeoff --runs-dir RUNS [--clearances 0 0.3 0.6 1.0]
        [--human-clearances 0.3 0.6 1.0 1.5] [--seeds 5]
        [--episodes 20] [--tables benchmarks/orchard.json benchmarks/orchard_observe_humans.json …]

``RUNS`` holds the trained workers (``make train ENV=orchard ARGS="--runs-dir RUNS"``).
"""

from __future__ import annotations

import argparse
import itertools
import json
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "orchard_tradeoff.json"
PLOT = ROOT / "benchmarks" / "plots" / "orchard_tradeoff.png"
TABLES = tuple(ROOT / "benchmarks" / f"orchard{v}.json" for v in (
    "", "_observe_humans", "_observe_humans_600k", "_touch_penalty2", "_touch_penalty3_600k", "_evade"))
"""The tables drawn by default: the pipeline's on the default task and on the variants of
``experiments/README.md``'s orchard section, and ``experiments.orchard_evade``'s rows."""
PLACEHOLDER_STEPS = 10_000
"""A table whose flat DDPG and PPO trained fewer env steps per seed than this (``--flat-steps 2048``,
to save the time of a variant run) has untrained flat rows; they are not drawn."""
COLUMNS = ("apples", "collisions", "human_collisions", "base_travel_m", "steps_per_apple")


def human_rule(obs, human_clearance: float, base_clearance: float = 0.3):
    """:func:`~hrljax.envs.orchard.harvest_rule`, overridden by ``base_avoid`` while the nearest
    walking human closes on the platform with less than ``human_clearance`` [m] between them.

    Args:
      obs: float32 [..., 53], the full task's observation with ``observe_humans``.

    Returns:
      int32 [...], an index into :data:`~hrljax.envs.orchard.WORKER_ORDER`.
    """
    import jax.numpy as jnp

    from hrljax.envs.orchard import WORKER_ORDER, harvest_rule
    from hrljax.envs.orchard.orchard import OBS_SIZE, nearest_human

    _, _, gap, closing = nearest_human(obs)
    choice = harvest_rule(obs[..., :OBS_SIZE], base_clearance=base_clearance)
    return jnp.where((gap < human_clearance) & closing, WORKER_ORDER.index("base_avoid"), choice).astype(jnp.int32)


def evaluate(runs_dir: str, clearances: list[float], seeds: int, episodes: int, progress: bool = True,
             human_clearances: list[float] = ()) -> dict:
    """``{policy name: the pipeline's row}`` for the rule at each clearance, the human rule at
    each human clearance, ``still`` and ``only base_avoid``."""
    import functools

    import jax
    import jax.numpy as jnp
    from tqdm import tqdm

    import hrljax
    from hrljax.envs.orchard import WORKER_ORDER, harvest_rule
    from hrljax.pipelines.orchard import EVAL_KEY, evaluate_policy, rule_policy

    full = hrljax.make("orchard")
    avoid = WORKER_ORDER.index("base_avoid")
    # (name, the rule's base clearance [m] or None, a builder of the policy)
    policies = [(f"rule {c:g}", c, lambda c=c: rule_policy(full, runs_dir, functools.partial(harvest_rule, base_clearance=c)))
                for c in clearances]
    seen = hrljax.make("orchard", observe_humans=True)
    humans = [(f"human rule {d:g}", d, lambda d=d: rule_policy(seen, runs_dir, functools.partial(human_rule, human_clearance=d)))
              for d in human_clearances]
    policies.append(("still", None, lambda: (lambda obs, key: jnp.zeros(full.action_size))))
    policies.append(("only base_avoid", None,
                     lambda: rule_policy(full, runs_dir, lambda obs: jnp.full(obs.shape[:-1], avoid, jnp.int32))))
    rows = {}
    todo = [(full, p, False) for p in policies] + [(seen, p, True) for p in humans]
    for env, (name, clearance, build), human in tqdm(todo, desc="orchard trade-off", unit="policy",
                                                     disable=not progress):
        rows[name] = evaluate_policy(env, build(), seeds, episodes, jax.random.PRNGKey(EVAL_KEY))
        rows[name]["base_clearance_m"] = 0.3 if human else clearance
        if human:
            rows[name]["human_clearance_m"] = clearance
    return rows


def table_rows(tables: dict) -> list[tuple[str, str, dict]]:
    """``(agent, table, row)`` of every pipeline-table row worth drawing, in order: not ``rule``
    (measured here, as ``rule 0.3``), ``random`` only from the first table (it moves alike under
    any task reward), and no flat baseline trained for fewer than :data:`PLACEHOLDER_STEPS`.

    ``tables`` maps a name to a pipeline JSON (``{"meta": …, "results": {agent: row}}``)."""
    out, seen_random = [], False
    for table, saved in tables.items():
        flat_steps = saved.get("meta", {}).get("config", {}).get("flat_steps", PLACEHOLDER_STEPS)
        for name, r in saved["results"].items():
            if name == "rule" or (name == "random" and seen_random):
                continue
            if name in ("ddpg", "ppo") and flat_steps < PLACEHOLDER_STEPS:
                continue
            seen_random |= name == "random"
            out.append((name, table, r))
    return out


def markdown(rows: dict, tables: dict, meta: dict) -> str:
    """The measured policies, then the agents of ``tables``, one line each (mean ± std over seeds)."""
    lines = ["# Orchard: apples against collisions (`python -m experiments.orchard_tradeoff`)", "",
             f"{meta['seeds']} seeds × {meta['episodes']} episodes per row from the pipeline's evaluation key; "
             "the rows `agent (table)` are read from the pipeline tables named (the same protocol; "
             f"random once, and no flat baseline trained for fewer than {PLACEHOLDER_STEPS:,} steps). "
             "`human rule` rows run on the full task with `observe_humans` (the same dynamics and episodes).", "",
             "| policy | apples | collisions | with humans | base travel m | steps/apple |", "|---|---|---|---|---|---|"]

    def line(name, r):
        cells = [f"{r[c]['mean']:.2f} ± {r[c]['std']:.2f}" if c in ("apples", "collisions") else f"{r[c]['mean']:.2f}"
                 for c in COLUMNS]
        return f"| {name} | " + " | ".join(cells) + " |"

    lines += [line(name, r) for name, r in rows.items()]
    lines += [line(f"{name} ({table})", r) for name, table, r in table_rows(tables)]
    return "\n".join(lines) + "\n"


def plot(rows: dict, tables: dict, path: pathlib.Path) -> None:
    """Apples (y) against collisions (x) per episode: the rule's clearance sweep as a line, the
    other policies and the tables' agents as points with ±1 std bars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hrljax.eval.plots import save_figure

    fig, ax = plt.subplots(figsize=(10, 5.5))
    for key, color, label in (("base_clearance_m", "grey", "rule, base clearance c [m]"),
                              ("human_clearance_m", "tab:brown", "human rule, human clearance d [m]")):
        sweep = [(r["collisions"]["mean"], r["apples"]["mean"], r[key]) for r in rows.values()
                 if r.get(key) is not None and (key == "human_clearance_m" or "human_clearance_m" not in r)]
        if sweep:
            ax.plot([s[0] for s in sweep], [s[1] for s in sweep], "o-", color=color, mfc="white", label=label)
        for x, y, c in sweep:
            ax.annotate(f"{c:g}", (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7, color=color)
    fixed = iter("x+13")
    for name, r in rows.items():
        if r["base_clearance_m"] is None:  # still, only base_avoid: both at (0, 0)
            ax.plot(r["collisions"]["mean"], r["apples"]["mean"], next(fixed), color="black", ms=10, label=name)
    markers = dict(zip(tables, itertools.cycle("sD^v<>p*h")))
    colors = {}
    for name, table, r in table_rows(tables):
        marker = markers[table]
        color = colors.setdefault(name, f"C{len(colors)}")
        ax.errorbar(r["collisions"]["mean"], r["apples"]["mean"], xerr=r["collisions"]["std"],
                    yerr=r["apples"]["std"], fmt=marker, color=color, ms=6, capsize=2, label=f"{name} ({table})")
    ax.set(xlabel="collisions per episode", ylabel="apples picked per episode",
           title="Orchard: harvesting against collisions (same episodes for every policy)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # outside: the points fill the axes
    save_figure(fig, path, dpi=130)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs-dir", default="runs", help="where the trained workers are")
    p.add_argument("--clearances", nargs="+", type=float, default=[0.0, 0.15, 0.3, 0.45, 0.6, 0.8, 1.0, 1.5])
    p.add_argument("--human-clearances", nargs="*", type=float, default=[0.3, 0.6, 1.0, 1.5])
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--tables", nargs="*", default=[str(t) for t in TABLES], help="pipeline JSONs to draw beside")
    p.add_argument("--out", default=str(OUT))
    p.add_argument("--plot", default=str(PLOT))
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--plot-only", action="store_true", help="redraw the PNG and the table from --out")
    args = p.parse_args(argv)
    if any(c < 0 for c in args.clearances + args.human_clearances):
        p.error(f"--clearances and --human-clearances must be >= 0 m, got {args.clearances} {args.human_clearances}")

    out = pathlib.Path(args.out)
    tables = {pathlib.Path(t).stem: json.loads(pathlib.Path(t).read_text()) for t in args.tables}
    if args.plot_only:
        saved = json.loads(out.read_text())
        meta, rows = saved["meta"], saved["results"]
    else:
        from hrljax.io.cache import enable_compilation_cache

        enable_compilation_cache()
        rows = evaluate(args.runs_dir, args.clearances, args.seeds, args.episodes, progress=not args.no_progress,
                        human_clearances=args.human_clearances)
        meta = {"runs_dir": args.runs_dir, "seeds": args.seeds, "episodes": args.episodes, "tables": args.tables}
        out.write_text(json.dumps({"meta": meta, "results": rows}, indent=1) + "\n")
    out.with_suffix(".md").write_text(markdown(rows, tables, meta))
    plot(rows, tables, pathlib.Path(args.plot))
    print(f"wrote {out}, {out.with_suffix('.md')}, {args.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
