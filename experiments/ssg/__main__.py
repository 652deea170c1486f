"""The dissertation's full SSG study (its §4.2–4.4) from our own trained agents.

`python -m experiments.ssg [--envs point_maze ...] [--agents td3 hiro ...] [--train-missing]`
(`make ssg`)

1. Agents: the newest run of each agent under `runs/<env>/` — 5 vmapped seeds each, trained by
   `experiments/hrl_point.py` (`--train-missing` trains the absent ones with its settings).
2. Sweeps (`hrljax.eval.sweep`): noise, FGSM from manager and worker, scale, start range,
   and the dependency types; 100 episodes per point and instance → `benchmarks/ssg/<env>.json`.
3. Figures of all envs together → `benchmarks/ssg/` (`hrljax.eval.plots`).
4. `benchmarks/ssg/result.json` and `result.md`: per env and agent, the clean return and the
   mean return over the attacked or changed points of each family (mean over instances), and the
   dissertation's claims checked against them.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import time

import numpy as np

from experiments.report import with_provenance
from hrljax.agents.runs import load_run
from hrljax.eval import sweep as sw
from hrljax.eval.plots import plot_sweep
from hrljax.io.cache import enable_compilation_cache
from hrljax.io.runs import find_runs
from hrljax.runtime import use_host_devices

ROOT = pathlib.Path(__file__).resolve().parents[2]
OUT = ROOT / "benchmarks" / "ssg"
PLOTS = OUT
ENVS = ("point_maze", "point_push", "point_fall")
AGENTS = ("td3", "hiro", "hiro_random", "hiro_pheromone", "hiro_dqn", "hiro_blend", "hiro_frozen")
RANDOM_MANAGER = "hiro_random"


def _mean(rows, **match) -> float:
    vals = [r["mean_return"] for r in rows if all(r[k] == v if not callable(v) else v(r[k]) for k, v in match.items())]
    return float(np.mean(vals)) if vals else float("nan")


def summarise(rows: list[dict]) -> dict:
    """Per (env, agent): clean return and family means over the attacked / changed points."""
    out: dict = {}
    for env in sorted({r["env"] for r in rows}):
        for agent in sorted({r["agent"] for r in rows if r["env"] == env}):
            rs = [r for r in rows if r["env"] == env and r["agent"] == agent]
            nonzero = lambda v: v > 0  # noqa: E731
            out.setdefault(env, {})[agent] = {
                "clean": _mean(rs, attack="noise", value=0.0),
                "noise": _mean(rs, attack="noise", type=lambda t: t in (None, 1), value=nonzero),
                "fgsm_untargeted_worker": _mean(rs, attack="fgsm_untargeted", level=lambda lv: lv in ("worker", "agent"),
                                                value=nonzero),
                "fgsm_targeted_worker": _mean(rs, attack="fgsm_targeted", level=lambda lv: lv in ("worker", "agent"),
                                              value=nonzero),
                "fgsm_untargeted_manager": _mean(rs, attack="fgsm_untargeted", level="manager", value=nonzero),
                "fgsm_targeted_manager": _mean(rs, attack="fgsm_targeted", level="manager", value=nonzero),
                "scale": _mean(rs, attack="scale", value=lambda v: v != 4.0),
                "start_range": _mean(rs, attack="start_range", value=lambda v: v > 0.1 + 1e-9),
            }
    return out


def claims(summary: dict) -> list[dict]:
    """The dissertation's claims, each as what our numbers say (per env)."""
    out = []
    for env, agents in summary.items():
        if "hiro" in agents and "td3" in agents:
            h, t = agents["hiro"], agents["td3"]
            sec_h = np.nanmean([h["fgsm_untargeted_worker"], h["fgsm_targeted_worker"]])
            sec_t = np.nanmean([t["fgsm_untargeted_worker"], t["fgsm_targeted_worker"]])
            out.append({"env": env, "claim": "HIRO is more secure than TD3 (FGSM, mean return over ε > 0)",
                        "hiro": float(sec_h), "td3": float(sec_t), "holds": bool(sec_h > sec_t)})
            out.append({"env": env, "claim": "HIRO is no safer than TD3 (random noise)",
                        "hiro": h["noise"], "td3": t["noise"], "holds": bool(h["noise"] <= t["noise"] + 1.0)})
        if RANDOM_MANAGER in agents:
            for family in ("scale", "start_range", "noise"):
                ranked = sorted(agents, key=lambda a: -np.nan_to_num(agents[a][family], nan=-1e9))
                out.append({"env": env, "claim": f"the random manager is best on {family}",
                            "best": ranked[0], "random": agents[RANDOM_MANAGER][family],
                            "best_value": agents[ranked[0]][family], "holds": ranked[0] == RANDOM_MANAGER})
    return out


def markdown(summary: dict, checked: list[dict]) -> str:
    cols = ["clean", "noise", "fgsm_untargeted_worker", "fgsm_targeted_worker", "fgsm_untargeted_manager",
            "fgsm_targeted_manager", "scale", "start_range"]
    lines = ["# SSG summary (mean return; mean over instances and over the attacked / changed points)", ""]
    for env, agents in summary.items():
        lines += [f"## {env}", "", "| agent | " + " | ".join(cols) + " |", "|---" * (len(cols) + 1) + "|"]
        for agent, vals in agents.items():
            lines.append(f"| {agent} | " + " | ".join("–" if np.isnan(vals[c]) else f"{vals[c]:.1f}" for c in cols) + " |")
        lines.append("")
    lines += ["## The dissertation's claims, as measured", "", "| env | claim | measured | holds |", "|---|---|---|---|"]
    for c in checked:
        measured = ", ".join(f"{k} {v:.1f}" if isinstance(v, float) else f"{k} {v}" for k, v in c.items()
                             if k not in ("env", "claim", "holds"))
        lines.append(f"| {c['env']} | {c['claim']} | {measured} | {'yes' if c['holds'] else 'no'} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", nargs="+", default=list(ENVS))
    p.add_argument("--agents", nargs="+", default=list(AGENTS))
    p.add_argument("--runs-dir", default=str(ROOT / "runs"))
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--train-missing", action="store_true", help="train absent agents with experiments.hrl_point")
    p.add_argument("--train-steps", type=int, default=300_000)
    p.add_argument("--summary-only", action="store_true", help="redo figures and summary from the saved rows")
    p.add_argument("--out-dir", default=str(OUT))
    p.add_argument("--plots-dir", default=str(PLOTS))
    p.add_argument("--devices", type=int, default=None, help="XLA host devices for the sweeps (default: one per core)")
    args = p.parse_args(argv)
    if not args.summary_only:
        use_host_devices(args.devices)
    enable_compilation_cache()
    out_dir, plots_dir = pathlib.Path(args.out_dir), pathlib.Path(args.plots_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    config = sw.SweepConfig(episodes=args.episodes)
    for env in args.envs if not args.summary_only else []:
        have = {d.parent.name for d in find_runs(args.runs_dir, env)}
        missing = [a for a in args.agents if a not in have]
        if missing and args.train_missing:
            from experiments import hrl_point

            for algo in missing:
                hrl_point.run(algo, env, 5, args.train_steps, runs_dir=pathlib.Path(args.runs_dir))
        elif missing:
            print(f"{env}: no trained run of {', '.join(missing)} (use --train-missing); skipping them")
        agents = [a for a in args.agents if a in have or args.train_missing]
        path = out_dir / f"{env}.json"
        saved = json.loads(path.read_text()) if path.exists() else {"agents": {}, "rows": []}
        for run_dir in find_runs(args.runs_dir, env, agents):
            loaded = load_run(run_dir)
            t0 = time.perf_counter()
            rows = sw.sweep(loaded, config)
            wall = time.perf_counter() - t0
            saved["rows"] = [r for r in saved["rows"] if r["agent"] != loaded.algo] + rows
            saved["agents"][loaded.algo] = {"run_dir": str(run_dir), "instances": loaded.instances, "wall_s": wall}
            path.write_text(json.dumps(saved, indent=1) + "\n")
            print(f"{env} {loaded.algo}: {len(rows)} rows in {wall:.0f} s", flush=True)
    rows = [r for env in ENVS if (out_dir / f"{env}.json").exists()
            for r in json.loads((out_dir / f"{env}.json").read_text())["rows"]]
    figures = plot_sweep(rows, plots_dir)
    summary = summarise(rows)
    checked = claims(summary)
    (out_dir / "result.json").write_text(
        json.dumps(with_provenance("experiments.ssg", {"summary": summary, "claims": checked}), indent=1) + "\n")
    (out_dir / "result.md").write_text(markdown(summary, checked))
    print(markdown(summary, checked))
    print(f"figures: {', '.join(str(f) for f in figures)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
