"""The command line every MJCF generator shares (`make xml`; `python -m hrljax.envs.<env>.build_xml`).

Generated XML files are committed so that a reader can open them; each env's `build_xml.py`
builds their text from its constants, and `generate` writes them or, with `--check`,
reports the committed ones that differ (a test per env checks the same).
"""

from __future__ import annotations

import argparse
import pathlib


def generate(files: dict[pathlib.Path, str], argv: list[str] | None = None, description: str = "") -> int:
    """Writes every `path: text` of `files` (`--check`: writes nothing, exits 1 naming the
    stale ones); returns the process exit code."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--check", action="store_true", help="exit 1 if a committed file is stale")
    args = parser.parse_args(argv)
    stale = [str(p) for p, text in files.items() if not p.exists() or p.read_text() != text]
    if args.check:
        for p in files:
            print(f"{p}: {'stale' if str(p) in stale else 'up to date'}")
        return int(bool(stale))
    for p, text in files.items():
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
        print(f"wrote {p}")
    return 0
