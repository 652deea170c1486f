"""`python -m hrljax.train --env point_maze --algo td3 [--field value ...]` (`make train`).

The CLI reads two frozen dataclasses with `tyro`: `hrljax.runner.RunConfig` (what to run, where,
how often to checkpoint and evaluate) and the algorithm's own config (e.g.
`hrljax.agents.td3.TD3Config`), whose fields appear as flags (`--actor-lr 3e-4`), and hands both
to `hrljax.runner.train`, the one training path. `make train ENV=… ALGO=… ARGS="…"` calls
exactly this, so both build the same objects. `--num-seeds N` trains N seeds in one program with
`vmap`; `--resume RUN_DIR` (or `latest`) continues a run.

Exit codes: 0 done (or stopped by SIGTERM after saving), 1 a resume found no readable
checkpoint, 2 a bad value (the message names the field, the value and what was expected),
3 another process holds the run directory (its pid is named), 4 the disk filled up while
writing (the earlier checkpoints are intact). Run directories, checkpoints, manifests, the
lock, resume and fallback: `docs/runs.md`.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import typing

import tyro

import hrljax
from hrljax.agents.registry import agent
from hrljax.envs import make_config, train_defaults
from hrljax.io.checkpoint import NoReadableCheckpoint
from hrljax.io.errors import DiskFull, is_disk_full
from hrljax.io.lock import RunLocked
from hrljax.runner import RunConfig, train


def parse(argv: list[str] | None = None):
    """`(RunConfig, agent config)` from command-line `argv`; a bad value exits 2 (SystemExit) with a
    message naming the field, the value and what was expected."""
    argv = list(sys.argv[1:] if argv is None else argv)
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--algo", default=RunConfig.algo)
    pre.add_argument("--env", default=RunConfig.env)
    known, _ = pre.parse_known_args(argv)
    config_cls, _ = agent(known.algo)
    # the env's registered settings for this algorithm, if any, replace the generic defaults
    defaults = train_defaults(known.env, known.algo) if known.env in hrljax.registered() else {}

    # the run's and the agent's fields are top-level flags (`--seed`, `--actor-lr`); a hierarchy's
    # levels keep their own prefix (`--worker.batch-size`, `--manager.actor-lr`)
    top = tyro.conf.arg(name="")
    Args = dataclasses.make_dataclass("Args", [("run", typing.Annotated[RunConfig, top]),
                                               ("agent", typing.Annotated[config_cls, top])], frozen=True)
    default = Args(run=RunConfig(env=known.env, algo=known.algo), agent=config_cls(**defaults))
    try:
        args = tyro.cli(Args, args=argv, default=default, description=help_description(known.env),
                        prog="python -m hrljax.train")
    except ValueError as err:  # a bad run or agent field; tyro reports a level's (`--worker.*`) itself
        print(f"error: {err}", file=sys.stderr)
        raise SystemExit(2) from None
    return args.run, args.agent


def help_description(env: str) -> str:
    """The text above `--help`'s options: what the command does and, for a registered `env`,
    every field `--env-overrides` accepts with its type, default and docstring."""
    head = ("Train one agent on one env (make train ENV=... ALGO=...): a run directory under "
            "--runs-dir with config.json, metrics.jsonl, TensorBoard logs and checkpoints.")
    if env not in hrljax.registered():
        return head
    config = make_config(env)
    hints = typing.get_type_hints(type(config))
    docs = _field_docs(type(config))
    lines = [head, "", f"Env overrides for {env} (--env-overrides KEY=VALUE ...):"]
    for field in dataclasses.fields(config):
        kind = getattr(hints[field.name], "__name__", str(hints[field.name]))
        doc = docs.get(field.name, "")
        lines.append(f"  {field.name} ({kind}, default {getattr(config, field.name)!r}): {doc}")
    return "\n".join(lines)


def _field_docs(cls: type) -> dict[str, str]:
    """`{field: first sentence of its docstring}` for a dataclass (tyro's own docstring reader)."""
    out = {}
    for field in dataclasses.fields(cls):
        doc = tyro._docstrings.get_field_docstring(cls, field.name, ()) or ""
        out[field.name] = " ".join(doc.split()).split(". ")[0].rstrip(".")
    return out


def main(argv: list[str] | None = None) -> int:
    """CLI entry; returns the process exit code."""
    try:
        run, agent_config = parse(argv)
        train(run, agent_config, log=lambda msg: print(msg, file=sys.stderr))
    except NoReadableCheckpoint as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    except RunLocked as err:
        print(f"error: {err}", file=sys.stderr)
        return 3
    except (DiskFull, OSError) as err:
        if not is_disk_full(err):
            raise
        print(f"error: {err}", file=sys.stderr)
        return 4
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
