"""One writer per run directory: a lock file holding the writer's pid.

`RunLock` takes `<run>/run.lock` with `fcntl.flock` (the kernel releases it when the
holder exits, however it exits) and writes `{"pid", "host", "since"}` into it. A second
process on the same run is refused with `RunLocked`, naming the holder's pid. A file
left by a holder that died (SIGKILL, power loss) is stale: its flock is free, so the next
writer takes it and says which process left it. The file is emptied on release, never deleted
(deleting would let two processes lock two different files of the same name).

Within one process the lock is re-entrant: a second `RunLock` on a run this process
already holds shares the first one's lock (a pipeline that retries a run in-process is one
writer); the file is released when the last holder releases it.
"""

from __future__ import annotations

import datetime
import fcntl
import json
import os
import pathlib
import socket

LOCK_FILE = "run.lock"
"""The lock file's name inside a run directory."""

_HELD: dict[pathlib.Path, list] = {}
"""Run directories this process holds: `path -> [file object, holders]`."""


class RunLocked(RuntimeError):
    """Another live process holds the run directory."""


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class RunLock:
    """Holds `<run_dir>/run.lock` until `release` (or the end of a `with` block).

    Args:
      run_dir: the run directory (created).
      log: where the note on a stale lock goes (default: nowhere).

    Raises:
      RunLocked: another process holds it; the message names its pid, host and start time.
    """

    def __init__(self, run_dir: str | os.PathLike, log=None):
        run_dir = pathlib.Path(run_dir).resolve()
        run_dir.mkdir(parents=True, exist_ok=True)
        self.path = run_dir / LOCK_FILE
        self._released = False
        if self.path in _HELD:
            _HELD[self.path][1] += 1
            return
        f = open(self.path, "a+")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read(f)
            f.close()
            raise RunLocked(f"run directory {run_dir} is in use by process {holder.get('pid', '?')} on "
                            f"{holder.get('host', '?')} (since {holder.get('since', '?')}); lock file {self.path}. "
                            "Wait for it to finish or stop it; a lock whose process has died is taken over "
                            "automatically") from None
        stale = _read(f)
        if stale.get("pid") and log is not None:
            alive = stale.get("host") == socket.gethostname() and _pid_alive(int(stale["pid"]))
            log(f"{self.path}: took over a stale lock of process {stale['pid']} on {stale.get('host', '?')} "
                f"({'still running but no longer holding it' if alive else 'no longer running'})")
        f.seek(0)
        f.truncate()
        f.write(json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                            "since": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")}) + "\n")
        f.flush()
        _HELD[self.path] = [f, 1]

    def release(self) -> None:
        """Gives the lock up (idempotent); the last holder in this process empties and unlocks the file."""
        if self._released or self.path not in _HELD:
            return
        self._released = True
        held = _HELD[self.path]
        held[1] -= 1
        if held[1] > 0:
            return
        del _HELD[self.path]
        f = held[0]
        f.seek(0)
        f.truncate()
        f.flush()
        fcntl.flock(f, fcntl.LOCK_UN)
        f.close()

    def __enter__(self) -> RunLock:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def _read(f) -> dict:
    """The holder record in the open lock file `f` (`{}` when empty or not a record)."""
    f.seek(0)
    try:
        record = json.loads(f.read() or "{}")
    except ValueError:
        return {}
    return record if isinstance(record, dict) else {}
