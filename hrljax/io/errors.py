"""Errors of a run's writes that name what failed and what is left intact."""

from __future__ import annotations

import errno
import os
import pathlib
import shutil

DISK_FULL_ERRNOS = (errno.ENOSPC, errno.EDQUOT)
"""`errno` values of a full disk or an exhausted quota."""


class DiskFull(RuntimeError):
    """A write of the run failed because its filesystem is full; the message names the file,
    the free space and which checkpoints are still intact."""


def is_disk_full(err: BaseException) -> bool:
    """Whether `err` or an exception it was raised from (`__cause__`/`__context__`) is a
    full disk: an OSError with ENOSPC/EDQUOT, or a wrapped one whose text says so (tensorstore
    reports write errors as ValueError text)."""
    seen = set()
    while err is not None and id(err) not in seen:
        seen.add(id(err))
        if isinstance(err, OSError) and err.errno in DISK_FULL_ERRNOS:
            return True
        text = str(err).lower()
        if isinstance(err, DiskFull) or any(s in text for s in ("no space left on device", "disk quota exceeded", "enospc")):
            return True
        err = err.__cause__ or err.__context__
    return False


def free_bytes(path: str | os.PathLike) -> int | None:
    """Bytes free on the filesystem of `path` (or of its nearest existing parent); None if unknown."""
    path = pathlib.Path(path)
    while not path.exists() and path != path.parent:
        path = path.parent
    try:
        return shutil.disk_usage(path).free
    except OSError:
        return None


def disk_full(what: str, path: str | os.PathLike, intact: str = "") -> DiskFull:
    """A `DiskFull` for a failed write of `what` at `path`, with the free space;
    `intact` (e.g. "checkpoints 3, 4 are intact") is appended."""
    free = free_bytes(path)
    room = f"{free / 2**20:.1f} MiB free" if free is not None else "free space unknown"
    return DiskFull(f"no space left on device writing {what} ({path}; {room})"
                    + (f"; {intact}" if intact else ""))
