"""The product speaks of itself only, and its command line lists what it can run."""

from __future__ import annotations

import pathlib
import re
import subprocess

import pytest

import hrljax
from hrljax import train
from hrljax.agents.registry import algorithms

ROOT = pathlib.Path(__file__).resolve().parents[1]

WORK = "ses" + "sion"
"""A working period of the project (spelt in pieces, so this file does not match itself)."""
MACHINE = "ze" + "n5"
"""The development machine's nickname (in pieces, likewise)."""
HISTORY = re.compile(
    rf"\b{WORK}s? \d+|\biss" + r"ues? #?\d+\b|/t" + r"mp/|\.\./sh" + rf"ared|\b{MACHINE}\b", re.IGNORECASE)
"""Words that tell how the project was made, or point outside the repository."""

OUTSIDE = re.compile(r"\bSPEC\b|\b[Ss]eed 00\d\b")
"""References to the study notes the repository does not hold (each study's facts are in
`docs/studies/`, cited by the study's title)."""

NAMES = re.compile(f"{WORK}|{MACHINE}", re.IGNORECASE)
"""File-name parts that tell how a file was made (a run's date or machine, not its content)."""


def _tracked() -> list[str]:
    out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True)
    return [f for f in out.stdout.splitlines() if (ROOT / f).is_file()]


@pytest.fixture(scope="module")
def tracked():
    try:
        return _tracked()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")


def test_tracked_text_speaks_of_the_product_only(tracked):
    me = pathlib.Path(__file__).relative_to(ROOT).as_posix()
    found = []
    for name in tracked:
        if name == me:
            continue
        try:
            text = (ROOT / name).read_text(encoding="utf-8")
        except (UnicodeDecodeError, OSError):
            continue  # binary: plots, videos
        for number, line in enumerate(text.splitlines(), 1):
            if HISTORY.search(line) or OUTSIDE.search(line):
                found.append(f"{name}:{number}: {line.strip()[:120]}")
    assert not found, f"{len(found)} line(s) speak of how the project was made:\n" + "\n".join(found[:40])


def test_file_names_speak_of_their_content(tracked):
    bad = [name for name in tracked if NAMES.search(name)]
    assert not bad, f"file names that tell how they were made: {bad[:20]}"


def test_help_lists_every_env_and_algorithm(capsys):
    with pytest.raises(SystemExit) as stop:
        train.parse(["--help"])
    assert stop.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    text = text.replace("│", " ")
    words = set(re.findall(r"[a-z0-9_]+", text))
    missing = [n for n in hrljax.registered() + algorithms() if n not in words]
    assert not missing, f"--help does not name {missing}"
    assert "``" not in text and ":func:" not in text and ":class:" not in text, "reST markup in --help"


def test_help_for_an_env_lists_its_override_fields(capsys):
    with pytest.raises(SystemExit):
        train.parse(["--env", "mountain_car_continuous", "--help"])
    text = capsys.readouterr().out
    config = hrljax.envs.make_config("mountain_car_continuous")
    for field in config.__dataclass_fields__:
        assert f"  {field} (" in text, f"--help for mountain_car_continuous does not list {field}"


BENCH_REF = re.compile(r"(?<![:\w/])benchmarks/[A-Za-z0-9_./{},<>-]*[A-Za-z0-9_/}>]")
"""A path into `benchmarks/` named in text (not one inside `git show COMMIT:path`)."""


def test_every_benchmark_file_named_exists(tracked):
    """Docs, docstrings and help that cite a result cite a file the repository holds."""
    found = []
    for name in tracked:
        if name.startswith("benchmarks/") and name.endswith(".json"):
            continue  # records name their own inputs and outputs
        try:
            text = (ROOT / name).read_text(encoding="utf-8")
        except (UnicodeDecodeError, OSError):
            continue
        for number, line in enumerate(text.splitlines(), 1):
            for ref in BENCH_REF.findall(line):
                if "{" not in ref and "<" not in ref and not (ROOT / ref.rstrip(".")).exists():
                    found.append(f"{name}:{number}: {ref}")
    assert not found, "benchmark files named but not in the repository:\n" + "\n".join(found[:40])


REST = re.compile(r"``|:(?:func|class|meth|mod|data|attr):`")
"""reST inline markup; docstrings use Markdown backticks, as the docs and `--help` do."""


def test_docstrings_use_markdown_not_rest(tracked):
    me = pathlib.Path(__file__).relative_to(ROOT).as_posix()
    found = [f"{name}:{number}" for name in tracked
             if name.endswith(".py") and name != me and name.split("/")[0] in ("hrljax", "tests", "experiments")
             for number, line in enumerate((ROOT / name).read_text(encoding="utf-8").splitlines(), 1)
             if REST.search(line)]
    assert not found, f"reST markup at {found[:20]}"
