"""Loads MJCF models from `envs_xml/` with errors that name the file, the line and the problem.

MuJoCo's own parse errors read `XML Error: … Element 'joint', line 329` and never name the
file; compile-stage errors (bad references, inconsistent sizes) carry no line at all
(`docs/performance.md`, the pinned stack). `load_model` adds the path, the line where MuJoCo
gives one (or, for a missing mesh or texture file, the line that names it) and the problem in
plain words: an unknown element or attribute, a missing asset file, XML that is not well-formed.
"""

from __future__ import annotations

import pathlib
import re

import mujoco

XML_ROOT = pathlib.Path(__file__).resolve().parents[2] / "envs_xml"
"""The repository's `envs_xml/` folder; relative model paths are resolved against it."""

_LINE = re.compile(r"[Ll]ine(?: number=| )(\d+)")
_MISSING_FILE = re.compile(r"Error opening file '([^']+)'")
_UNKNOWN_ELEMENT = re.compile(r"unrecognized element Element '([\w:-]+)'")
_BAD_KEYWORD = re.compile(r"invalid keyword: '([^']*)' Element '([\w:-]+)'")
_UNKNOWN_ATTRIBUTE = re.compile(r"unrecognized attribute: '([\w:-]+)' Element '([\w:-]+)'")


class MjcfError(ValueError):
    """An MJCF file that MuJoCo could not parse or compile.

    Attributes:
      path: the file.
      line: 1-based line number where MuJoCo reported one, else None.
    """

    def __init__(self, path: pathlib.Path, line: int | None, detail: str):
        self.path = path
        self.line = line
        where = f"{path}, line {line}" if line is not None else f"{path}"
        super().__init__(f"bad MJCF in {where}: {detail}")


def resolve(path: str | pathlib.Path) -> pathlib.Path:
    """Absolute path of an MJCF file; a relative `path` is taken under `XML_ROOT`."""
    path = pathlib.Path(path)
    return path if path.is_absolute() else XML_ROOT / path


def load_model(path: str | pathlib.Path) -> mujoco.MjModel:
    """Parses and compiles one MJCF file.

    Args:
      path: absolute, or relative to `envs_xml/` (e.g. `"point/point_maze.xml"`).

    Raises:
      FileNotFoundError: naming the path, if there is no such file.
      MjcfError: naming the path and, where MuJoCo gives one, the line.
    """
    path = resolve(path)
    if not path.is_file():
        raise FileNotFoundError(f"no MJCF file at {path}")
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as err:
        line, detail = explain(path, " ".join(str(err).split()))
        raise MjcfError(path, line, detail) from err


def explain(path: pathlib.Path, detail: str) -> tuple[int | None, str]:
    """`(line, message)` for MuJoCo's error text `detail` about the MJCF file `path`: the
    problem first in plain words (an unknown element or attribute, a missing mesh or texture
    file and the line that names it, XML that is not well-formed), then MuJoCo's own text."""
    match = _LINE.search(detail)
    line = int(match.group(1)) if match else None
    missing = _MISSING_FILE.search(detail)
    if missing:
        wanted = pathlib.Path(missing.group(1))
        line = line or _line_naming(path, wanted.name)
        return line, f"missing asset file {wanted} (a mesh, texture or included file named in the model; " \
                     f"relative paths are taken from the model's folder and its compiler meshdir/texturedir); {detail}"
    element = _UNKNOWN_ELEMENT.search(detail)
    if element:
        return line, f"unknown element <{element.group(1)}> (not in MuJoCo's MJCF schema); {detail}"
    attribute = _UNKNOWN_ATTRIBUTE.search(detail)
    if attribute:
        name, owner = attribute.groups()
        return line, f"unknown attribute '{name}' of <{owner}> (not in MuJoCo's MJCF schema); {detail}"
    keyword = _BAD_KEYWORD.search(detail)
    if keyword:
        value, owner = keyword.groups()
        attr = _attribute_with(path, line, value)
        return line, (f"attribute {attr}=\"{value}\" of <{owner}>" if attr else f"value '{value}' of <{owner}>") \
            + f" is not one of the attribute's keywords; {detail}"
    if "XML_ERROR" in detail or "XML parse error" in detail:
        return line, f"not well-formed XML (an unclosed or mismatched tag, or bad syntax); {detail}"
    return line, detail


def _line_naming(path: pathlib.Path, name: str) -> int | None:
    """The 1-based line of `path` whose `file="..."` attribute ends with `name`, if any."""
    try:
        lines = path.read_text(errors="replace").splitlines()
    except OSError:
        return None
    pattern = re.compile(r"""file\s*=\s*["'][^"']*""" + re.escape(name) + r"""["']""")
    return next((i for i, text in enumerate(lines, 1) if pattern.search(text)), None)


def _attribute_with(path: pathlib.Path, line: int | None, value: str) -> str | None:
    """The name of the attribute on `line` of `path` whose value is `value`, if one is."""
    try:
        text = path.read_text(errors="replace").splitlines()[line - 1] if line else ""
    except (OSError, IndexError):
        return None
    match = re.search(r"""([\w:-]+)\s*=\s*["']""" + re.escape(value) + r"""["']""", text)
    return match.group(1) if match else None
