"""The headline intervals of the canonical results, and a `result.md` for the benchmark folders
whose script writes JSON only → `benchmarks/<study>/intervals.md`, `benchmarks/<name>/result.md`.

`python -m experiments.report [--root benchmarks]`

Reads the committed `result.json` files (nothing is trained or run) and, wherever a result
holds per-seed values, gives the mean over seeds with its 95 % bootstrap confidence interval
(`interval`: `rliable.library.get_interval_estimates`, the percentile bootstrap over
seeds). The study pages in `docs/studies/` quote these files. Verdicts follow the intervals:
two rows are "separable" only where their intervals do not overlap.

It also holds `with_provenance`, which every kept experiments script uses to write its
result with the command, commit, CPU and stack versions that made it.
"""

from __future__ import annotations

import argparse
import json
import pathlib

from hrljax.eval.stats import REPS, interval  # noqa: F401  (re-exported: `report.interval`)
from hrljax.pipelines.stages import provenance

ROOT = pathlib.Path(__file__).resolve().parents[1]


def with_provenance(module: str, result: dict) -> dict:
    """`result` with a leading `provenance` (`hrljax.pipelines.stages.provenance`)."""
    return {"provenance": provenance(module), **{k: v for k, v in result.items() if k != "provenance"}}




def cell(ci: dict, scale: float = 1.0, digits: int = 2) -> str:
    """`mean [low, high]` (× `scale`)."""
    if not ci["n"]:
        return "–"
    return f"{scale * ci['mean']:.{digits}f} [{scale * ci['low']:.{digits}f}, {scale * ci['high']:.{digits}f}]"


def orchard(res: dict) -> list[str]:
    """The orchard table's rows: apples, return, collisions, human collisions, travel, steps per apple."""
    cols = ("apples", "return", "collisions", "human_collisions", "base_travel_m", "steps_per_apple")
    cols = [c for c in cols if all(c in row for row in res["results"].values())]  # older records lack some
    lines = ["| agent | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    for name, row in res["results"].items():
        lines.append(f"| {name} | " + " | ".join(cell(interval(row[c]["per_seed"])) for c in cols) + " |")
    return lines


def panda(res: dict) -> list[str]:
    """The Panda study's random-episode rows: success and collision rates [%]."""
    lines = ["| controller | success [%] | collision [%] |", "|---|---|---|"]
    for name, row in res["random"].items():
        lines.append(f"| {name} | {cell(interval(row['success']['per_seed']), 100, 1)} | "
                     f"{cell(interval(row['collision']['per_seed']), 100, 1)} |")
    lines += ["", "Fixed scenarios (all five together):", "", "| controller | success [%] | collision [%] |",
              "|---|---|---|"]
    for name, row in res["scenarios"]["all"].items():
        lines.append(f"| {name} | {cell(interval(row['success']['per_seed']), 100, 1)} | "
                     f"{cell(interval(row['collision']['per_seed']), 100, 1)} |")
    return lines


def hrl_point(res: dict) -> list[str]:
    """Every row of the HRL adversarial study: the final 100-episode average per seed."""
    lines = ["| env | row | steps per seed | seeds ≥ 90 at the end | final avg100 |", "|---|---|---|---|---|"]
    for r in sorted(res["runs"], key=lambda r: (r["env"], r.get("label", r["algo"]))):
        lines.append(f"| {r['env']} | {r.get('label', r['algo'])} | {r['total_steps']:,} | "
                     f"{r['seeds_solved']}/{r['seeds']} | {cell(interval(r['final_avg100']), 1, 1)} |")
    return lines


STUDIES = {"orchard": orchard, "panda": panda, "hrl_point": hrl_point}
"""Folder → the function giving its interval table."""

TITLES = {
    "mountain_car": "MountainCar: env steps and wall-clock to the solved threshold, per agent",
    "compile": "Compile time and steady throughput of agent chunks on PointMaze",
    "ppo_vs_brax": "hrljax PPO against Brax PPO, same env and budget, in one process",
    "point_maze_td3": "TD3 on PointMaze, 5 vmapped seeds against 1",
    "geometry": "Skin distances: closed forms against golden-section search",
    "kinematics_reuse": "The Panda step with and without reusing its sensing kinematics",
    "trace_reuse": "What tracing costs an orchard program, and four ways to trace less",
    "xla_cpu_runtime": "The orchard bench under jaxlib's two CPU runtimes",
    "env_program_times": "Tracing, compiling and running a test's MJX programs",
}
"""The benchmark folders whose script writes JSON only, and the title of their `result.md`."""


def _leaves(tree, prefix: str = "", limit: int = 12):
    """`(path, value)` of the scalar leaves of `tree`; lists longer than `limit` (curves) skipped."""
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from _leaves(v, f"{prefix}.{k}" if prefix else str(k), limit)
    elif isinstance(tree, list):
        if len(tree) <= limit and all(not isinstance(v, (dict, list)) for v in tree):
            yield prefix, ", ".join(_fmt(v) for v in tree)
        elif len(tree) <= limit:
            for i, v in enumerate(tree):
                yield from _leaves(v, f"{prefix}[{i}]", limit)
    else:
        yield prefix, _fmt(tree)


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def generic(name: str, res: dict) -> str:
    """A `result.md` listing a JSON-only result: its provenance, then every scalar."""
    prov = res.get("provenance", {})
    lines = [f"# {TITLES[name]}", "", f"Made by `{prov.get('command', 'not recorded')}` at commit "
             f"`{prov.get('commit', 'not recorded')}`; CPU: {prov.get('cpu', 'not recorded')}.", "",
             "| field | value |", "|---|---|"]
    lines += [f"| `{k}` | {v} |" for k, v in _leaves({k: v for k, v in res.items() if k != "provenance"})]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--root", default=str(ROOT / "benchmarks"), help="the folder of the canonical results")
    args = p.parse_args(argv)
    root = pathlib.Path(args.root)
    for name, table in STUDIES.items():
        path = root / name / "result.json"
        if not path.exists():
            continue
        res = json.loads(path.read_text())
        method = interval([0.0, 1.0])["method"]
        text = [f"# {name}: means over seeds with 95 % bootstrap confidence intervals", "",
                f"From `{path.relative_to(root.parent) if root.parent in path.parents else path}` by "
                f"`python -m experiments.report` ({method}, {REPS} resamples); `mean [low, high]`.", "",
                *table(res)]
        (root / name / "intervals.md").write_text("\n".join(text) + "\n")
        print(f"wrote {root / name / 'intervals.md'}")
    for name in TITLES:
        path = root / name / "result.json"
        if path.exists():
            (root / name / "result.md").write_text(generic(name, json.loads(path.read_text())))
            print(f"wrote {root / name / 'result.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
