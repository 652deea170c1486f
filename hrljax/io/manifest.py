"""Content manifests of checkpoints: a SHA-256 of every file, written after orbax commits.

Orbax stores no checksums: a flipped byte inside an array file restores silently and the run
trains on garbage. So `hrljax.io.checkpoint.Checkpointer` writes `MANIFEST.json` into
each checkpoint folder once orbax has committed it (the file goes through a temporary file
renamed over it, so it is whole or absent), and verifies it before every restore::

    {"format": 1, "algorithm": "sha256",
     "files": {"arrays/ocdbt.process_0/d/64c9…": {"size": 1314979, "sha256": "9f2c…"}, …}}

Paths are relative to the checkpoint folder, in POSIX form. A file that is missing, has another
size or another hash fails the check (`ManifestMismatch`); files the manifest does not
list (none are written after it) are not read. A checkpoint without a manifest (saved before
manifests existed, or killed between orbax's commit and the manifest) is not an error: the
check returns False and the caller notes it.
"""

from __future__ import annotations

import hashlib
import json
import pathlib

from hrljax.io.logging import write_whole

MANIFEST = "MANIFEST.json"
"""The manifest's file name inside a checkpoint folder."""

FORMAT = 1
"""Version of the manifest layout (the `format` key)."""


class ManifestMismatch(ValueError):
    """A checkpoint's files differ from its manifest (corrupted, truncated or missing)."""


def file_sha256(path: pathlib.Path) -> str:
    """Hex SHA-256 of the bytes of `path` (read in blocks, so large files stay out of memory)."""
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def _files(folder: pathlib.Path) -> list[pathlib.Path]:
    """Every regular file under `folder` except the manifest and its temporary file, sorted."""
    skip = {MANIFEST, MANIFEST + ".tmp"}
    return sorted(p for p in folder.rglob("*") if p.is_file() and not (p.parent == folder and p.name in skip))


def write_manifest(folder: str | pathlib.Path) -> pathlib.Path:
    """Hashes every file under the checkpoint `folder` and writes `folder/MANIFEST.json`
    atomically; returns its path. Raises OSError when it cannot be written (disk full)."""
    folder = pathlib.Path(folder)
    files = {p.relative_to(folder).as_posix(): {"size": p.stat().st_size, "sha256": file_sha256(p)}
             for p in _files(folder)}
    path = folder / MANIFEST
    write_whole(path, json.dumps({"format": FORMAT, "algorithm": "sha256", "files": files}, indent=1) + "\n")
    return path


def verify_manifest(folder: str | pathlib.Path) -> bool:
    """Checks every file the manifest of checkpoint `folder` lists.

    Returns:
      True when all match; False when the folder has no manifest (nothing to check).

    Raises:
      ManifestMismatch: naming the first file that is missing, has another size or another
        SHA-256, or the manifest itself when it is not readable JSON of this layout.
    """
    folder = pathlib.Path(folder)
    path = folder / MANIFEST
    if not path.is_file():
        return False
    try:
        manifest = json.loads(path.read_text())
        files = manifest["files"]
        if manifest.get("format") != FORMAT or manifest.get("algorithm") != "sha256" or not isinstance(files, dict):
            raise ValueError(f"format {manifest.get('format')!r}, algorithm {manifest.get('algorithm')!r}")
    except (ValueError, KeyError, TypeError, UnicodeDecodeError) as err:
        raise ManifestMismatch(f"{path} is not a readable manifest ({type(err).__name__}: {err})") from None
    for name, want in sorted(files.items()):
        target = folder / name
        if not target.is_file():
            raise ManifestMismatch(f"{name} is missing (listed in {MANIFEST})")
        size = target.stat().st_size
        if size != want["size"]:
            raise ManifestMismatch(f"{name} has {size} bytes, its manifest says {want['size']}")
        if file_sha256(target) != want["sha256"]:
            raise ManifestMismatch(f"{name} does not match its SHA-256 in {MANIFEST} (same size, other bytes)")
    return True
