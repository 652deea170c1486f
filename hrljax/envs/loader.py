"""Loads MJCF models from ``envs_xml/`` with errors that name the file and the line.

MuJoCo's own parse errors read ``XML Error: … Element 'joint', line 329`` and never name the
file; compile-stage errors (bad references, inconsistent sizes) carry no line at all
(`docs/performance.md`, the pinned stack). :func:`load_model` adds the path, and the line where MuJoCo gives one.
"""

from __future__ import annotations

import pathlib
import re

import mujoco

XML_ROOT = pathlib.Path(__file__).resolve().parents[2] / "envs_xml"
"""The repository's ``envs_xml/`` folder; relative model paths are resolved against it."""

_LINE = re.compile(r"line (\d+)")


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
    """Absolute path of an MJCF file; a relative ``path`` is taken under :data:`XML_ROOT`."""
    path = pathlib.Path(path)
    return path if path.is_absolute() else XML_ROOT / path


def load_model(path: str | pathlib.Path) -> mujoco.MjModel:
    """Parses and compiles one MJCF file.

    Args:
      path: absolute, or relative to ``envs_xml/`` (e.g. ``"point/point_maze.xml"``).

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
        detail = " ".join(str(err).split())
        match = _LINE.search(detail)
        raise MjcfError(path, int(match.group(1)) if match else None, detail) from err
