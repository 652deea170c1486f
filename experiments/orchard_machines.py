"""The orchard pipeline's table from the same code on other machines, side by side
→ ``benchmarks/orchard_machines.{json,md}``.

``python -m experiments.orchard_machines [--tables LABEL=PATH ...]``

XLA compiles for the CPU it runs on, so one command gives other floats on another machine, and
training turns those into other policies (:mod:`hrljax.runtime`). Each input is a pipeline's
``orchard.json`` (``make train ENV=orchard``); the defaults are the committed table and session 35's
two clean-clone runs of the same code on an AVX-512 machine, natively and under
``XLA_FLAGS=--xla_cpu_max_isa=AVX2`` (their logs: ``benchmarks/logs/orchard_pipeline_session35_*.log``).
This script only reads and compares them: per agent, the means over seeds of the table's headline
columns; per table, HDDPG's collisions against random's and seed 000's claim.
"""

from __future__ import annotations

import argparse
import json
import pathlib

from hrljax.pipelines.orchard import ROWS

ROOT = pathlib.Path(__file__).resolve().parents[1]

TABLES = ("committed=benchmarks/orchard.json", "avx512=benchmarks/orchard_zen5.json",
          "avx512_capped_avx2=benchmarks/orchard_zen5_avx2.json")
"""``LABEL=PATH`` (relative to the repository) of each table compared by default."""
ABOUT = {"committed": "session 19, on an earlier machine whose CPU was not recorded (sessions 23–31 "
                      "reproduced it cell for cell there, 1204–1826 s)",
         "avx512": "session 35, on an AMD EPYC (family 26, model 2) with AVX-512",
         "avx512_capped_avx2": "session 35, the same machine under `XLA_FLAGS=--xla_cpu_max_isa=AVX2`"}
"""What is known of the machine behind each default table (a table from before session 35 does not
record its CPU; later ones do, in ``meta.code.cpu``)."""
AGENTS = ROWS
"""The pipeline's rows, in its order (:data:`hrljax.pipelines.orchard.ROWS`)."""
COLUMNS = ("return", "apples", "collisions", "human_collisions", "base_travel_m", "steps_per_apple")
"""The compared columns (means over seeds)."""


def compare(tables: dict[str, dict]) -> dict:
    """``tables`` (label → a pipeline's ``orchard.json``) → per label: the wall-clock, the means of
    :data:`COLUMNS` per agent, HDDPG's collisions relative to random's (``hddpg / random − 1``) and
    which parts of seed 000's claim held."""
    out = {}
    for label, table in tables.items():
        rows = table["results"]
        means = {agent: {c: rows[agent][c]["mean"] for c in COLUMNS} for agent in AGENTS}
        out[label] = {"wall_s": table["meta"]["wall_s"], "cpu": table["meta"].get("code", {}).get("cpu"),
                      "means": means,
                      "hddpg_collisions_vs_random": means["hddpg"]["collisions"] / means["random"]["collisions"] - 1,
                      "claims": {c["measure"]: c["holds"] for c in table["meta"]["claims"]}}
    return out


def markdown(result: dict, sources: dict[str, str]) -> str:
    """The comparison as a markdown page."""
    labels = list(result)
    lines = ["# The orchard table from the same code on other machines (`python -m experiments.orchard_machines`)", "",
             "Means over the seeds of each table's rows. The tables:", ""]
    for label in labels:
        about = result[label]["cpu"] or ABOUT.get(label, "CPU not recorded")
        lines.append(f"- `{label}`: `{sources[label]}`, {about}.")
    lines.append("")
    measures = list(result[labels[0]]["claims"])  # the pipeline's check_claims, in its order
    lines += ["| table | pipeline wall s | HDDPG collisions vs random | " + " | ".join(measures) + " |",
              "|---|---|---|" + "---|" * len(measures)]
    for label in labels:
        r = result[label]
        holds = ["yes" if held else "no" for held in r["claims"].values()]
        lines.append(f"| {label} | {r['wall_s']:.0f} | {100 * r['hddpg_collisions_vs_random']:+.0f} % | " + " | ".join(holds) + " |")
    lines += ["", "The last three columns: whether seed 000's claim (HDDPG best) held in that table.", ""]
    header = "| agent | " + " | ".join(f"{c} ({label})" for c in ("apples", "collisions", "return") for label in labels) + " |"
    lines += [header, "|---|" + "---|" * (3 * len(labels))]
    for agent in AGENTS:
        cells = [f"{result[label]['means'][agent][c]:.2f}" for c in ("apples", "collisions", "return") for label in labels]
        lines.append(f"| {agent} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    """Reads the tables, writes ``--out``'s ``.json`` and ``.md``; returns a process exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tables", nargs="+", default=list(TABLES), help="LABEL=PATH of each orchard.json")
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "orchard_machines"),
                        help="path without suffix of the .json and .md written")
    args = parser.parse_args(argv)
    sources = {}
    for item in args.tables:
        label, sep, path = item.partition("=")
        if not sep or not label or not path:
            parser.error(f"--tables takes LABEL=PATH, got {item!r}")
        sources[label] = path
    tables = {}
    for label, path in sources.items():
        full = pathlib.Path(path) if pathlib.Path(path).is_absolute() else ROOT / path
        if not full.exists():
            parser.error(f"--tables {label}: no file {full}")
        tables[label] = json.loads(full.read_text())
    result = compare(tables)
    out = pathlib.Path(args.out)
    out.with_suffix(".json").write_text(json.dumps({"command": "python -m experiments.orchard_machines",
                                                    "tables": sources, "result": result}, indent=1) + "\n")
    text = markdown(result, sources)
    out.with_suffix(".md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
