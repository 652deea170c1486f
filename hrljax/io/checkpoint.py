"""Full-state checkpoints with orbax (no pickle anywhere).

A checkpoint is the whole training-state pytree of a run — parameters, target parameters,
optimiser states, replay buffer, normaliser, RNG keys, environment state, counters — saved as
orbax `StandardSave` (tensorstore arrays plus JSON metadata) under `<run>/checkpoints/<step>`.
Restoring needs an abstract target (the same pytree structure, e.g. from `trainer.init`),
so every leaf comes back with its dtype and shape and no Python object is ever unpickled.

Every checkpoint carries a manifest of its files' SHA-256 (`hrljax.io.manifest`), written
once orbax has committed it; a restore verifies it first, and a mismatch makes the checkpoint
unreadable like a file orbax cannot parse. A checkpoint saved before manifests existed restores
with a one-line note.

Reading falls back: if the newest checkpoint is unreadable (a crash mid-write, a corrupted
file), the previous one is tried and one line per failure names the checkpoint and the reason
(the traceback only with `verbose`); with `move_aside` (a resume) an unreadable one is
renamed `<step>.unreadable` so the run saves that step again. If none can be read,
`NoReadableCheckpoint` is raised rather than starting fresh silently. A save that finds
the disk full raises `hrljax.io.errors.DiskFull`, removes its partial files and leaves
the earlier checkpoints as they were.

A resume must restore the exact structure. Evaluation need not: `restore(like, strict=False)`
matches leaves by their path, so a run still loads after its env's state gained a field (the
new leaves keep `like`'s values, and the message names them); a leaf whose shape or dtype
changed is still an error.
"""

from __future__ import annotations

import pathlib
import shutil
import sys
import traceback
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import orbax.checkpoint as ocp

from hrljax.io.errors import disk_full, is_disk_full
from hrljax.io.manifest import verify_manifest, write_manifest

UNREADABLE = ".unreadable"
"""Suffix of a checkpoint folder a resume set aside as unreadable (`11.unreadable`)."""


class NoReadableCheckpoint(RuntimeError):
    """No checkpoint under a run directory could be restored."""


class StateMismatch(ValueError):
    """A readable checkpoint whose structure, shapes or dtypes are not the run's (never set aside)."""


class Checkpointer:
    """Saves and restores one run's state pytree by chunk index.

    Args:
      directory: the run's checkpoint folder (created).
      max_to_keep: newest checkpoints kept on disk (older ones are deleted).
    """

    def __init__(self, directory: str | pathlib.Path, max_to_keep: int = 3):
        self.directory = pathlib.Path(directory).resolve()
        options = ocp.CheckpointManagerOptions(max_to_keep=max_to_keep, create=True,
                                               enable_async_checkpointing=False)
        # handlers named up front, so a fresh manager can read a checkpoint's metadata (restore by path)
        handlers = {"arrays": ocp.StandardCheckpointHandler(), "paths": ocp.JsonCheckpointHandler()}
        self._manager = ocp.CheckpointManager(self.directory, options=options, item_handlers=handlers)

    def steps(self) -> list[int]:
        """Saved checkpoint indices, oldest first."""
        return sorted(self._manager.all_steps())

    def save(self, step: int, state: Any) -> None:
        """Writes `state` as checkpoint `step` and then its manifest (synchronously: on
        return both are on disk).

        Raises:
          DiskFull: the filesystem filled up; the partial checkpoint is removed and the earlier
            ones are untouched (their steps are named).
        """
        paths, arrays = _flatten(state)
        try:
            self._manager.save(step, force=True, args=ocp.args.Composite(
                arrays=ocp.args.StandardSave(arrays), paths=ocp.args.JsonSave(paths)))
            self._manager.wait_until_finished()
            write_manifest(self.directory / str(step))
        except Exception as err:
            if not is_disk_full(err):
                raise
            self._discard(step)
            raise disk_full(f"checkpoint {step}", self.directory / str(step),
                            f"checkpoints {self.steps() or 'none'} are intact") from err

    def _discard(self, step: int) -> None:
        """Removes checkpoint `step` and orbax's temporary folders for it (a failed save)."""
        for path in [self.directory / str(step), *self.directory.glob(f"{step}.orbax-checkpoint-tmp*")]:
            shutil.rmtree(path, ignore_errors=True)
        self._manager.reload()

    def restore(self, like: Any, log=None, strict: bool = True, initial: Callable[[], Any] | None = None,
                step: int | None = None, move_aside: bool = False, verbose: bool = False) -> tuple[int, Any]:
        """Restores the newest readable checkpoint (or checkpoint `step`) into the structure of `like`.

        Args:
          like: a pytree with the run's structure, shapes and dtypes: concrete (`trainer.init(key)`)
            or abstract (`jax.eval_shape(trainer.init, key)`, which skips compiling and running
            the init; zero-size leaves are then rebuilt as zeros).
          log: where fallback and missing-leaf messages go (default stderr).
          strict: the saved structure must be `like`'s exactly (a resume). False (evaluation):
            leaves are matched by path; those the checkpoint lacks keep `like`'s values.
          initial: for an abstract `like`, `() -> the concrete pytree` whose values the leaves
            the checkpoint lacks keep; called only when some are missing.
          step: restore this checkpoint (a chunk number, a name under the directory) and no other:
            no fallback when it is unreadable. None: the newest readable one.
          move_aside: rename each unreadable checkpoint `<step>.unreadable` (a resume, which
            then saves that step anew); one whose structure differs (`StateMismatch`)
            is left in place. Also removes the temporary folders of saves that never committed.
            Ignored with `step`. Only for the run's one writer (`hrljax.io.lock.RunLock`).
          verbose: also log the traceback of each failure (else one line each).

        Returns:
          `(step, state)`.

        Raises:
          NoReadableCheckpoint: none exists, or none could be read (each failure is named), or
            `step` is not among the saved ones (they are named).
        """
        log = log or (lambda msg: print(msg, file=sys.stderr))
        paths, arrays = _flatten(like)
        abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, arrays)
        failures = []
        candidates = list(reversed(self.steps()))
        if step is not None:
            if step not in candidates:
                raise NoReadableCheckpoint(f"no checkpoint {step} in {self.directory} (saved: {sorted(candidates)})")
            candidates, move_aside = [step], False
        if move_aside:
            self._clear_uncommitted(log)
        for step in candidates:
            try:
                state = self._restore_one(step, like, paths, abstract, strict, log, initial)
            except Exception as err:  # noqa: BLE001 - any unreadable checkpoint falls back
                failures.append(self._failed(step, err, move_aside and not isinstance(err, StateMismatch)))
                if verbose:
                    log(traceback.format_exc().rstrip())
                continue
            for i, failure in enumerate(failures):
                last = i + 1 == len(failures)
                log(f"checkpoint {failure}" + (f"; restored the previous one, {self.directory / str(step)}"
                                               if last else ""))
            return step, state
        if not failures:
            raise NoReadableCheckpoint(f"no checkpoint in {self.directory}")
        raise NoReadableCheckpoint("no readable checkpoint; tried: " + "; ".join(failures))

    def _clear_uncommitted(self, log) -> None:
        """Removes orbax's temporary folders of saves that never committed (a process killed
        mid-save); only a resume does this, holding the run's lock, so no live save is touched."""
        for path in sorted(self.directory.glob("*.orbax-checkpoint-tmp*")):
            shutil.rmtree(path, ignore_errors=True)
            log(f"removed {path}: a save that never committed (its process stopped mid-save)")
        self._manager.reload()

    def _restore_one(self, step: int, like: Any, paths: list[str], abstract: dict, strict: bool, log,
                     initial: Callable[[], Any] | None) -> Any:
        """Checkpoint `step` into `like` after verifying its manifest (see `restore`)."""
        if not verify_manifest(self.directory / str(step)):
            log(f"checkpoint {self.directory / str(step)} carries no manifest (saved before manifests, or "
                "killed before its manifest was written): restoring it unverified")
        if not strict:
            return self._restore_by_path(step, like, paths, abstract, log, initial)
        saved_paths = self._saved_paths(step)
        if saved_paths != paths:
            new, gone = sorted(set(paths) - set(saved_paths))[:3], sorted(set(saved_paths) - set(paths))[:3]
            raise StateMismatch(f"state structure differs from the run's (not saved: {new}; saved but "
                                f"not in the state: {gone})")
        saved = self._manager.restore(step, args=ocp.args.Composite(arrays=ocp.args.StandardRestore(abstract)))
        return _unflatten(like, saved["arrays"])

    def _failed(self, step: int, err: Exception, move_aside: bool) -> str:
        """`"<folder> is unreadable (<reason>)"`, the reason cut to one line;
        with `move_aside` the folder is first renamed `<step>.unreadable` (`-2`, … if taken)."""
        folder = self.directory / str(step)
        lines = str(err).strip().splitlines() or [""]
        reason = lines[0][:200] + (" …" if len(lines) > 1 or len(lines[0]) > 200 else "")
        text = f"{folder} is unreadable ({type(err).__name__}: {reason})"
        if move_aside and folder.is_dir():
            target, n = folder.with_name(folder.name + UNREADABLE), 1
            while target.exists():
                n += 1
                target = folder.with_name(f"{folder.name}{UNREADABLE}-{n}")
            folder.rename(target)
            self._manager.reload()
            text += f"; moved it to {target.name}"
        return text

    def _saved_paths(self, step: int) -> list[str]:
        """The leaf paths checkpoint `step` was saved with."""
        return self._manager.restore(step, args=ocp.args.Composite(paths=ocp.args.JsonRestore()))["paths"]

    def _restore_by_path(self, step: int, like: Any, paths: list[str], abstract: dict, log,
                         initial: Callable[[], Any] | None) -> Any:
        """Checkpoint `step` into `like`, leaves matched by path (`restore(strict=False)`)."""
        saved_paths = self._saved_paths(step)
        where = {path: f"{i:05d}" for i, path in enumerate(saved_paths)}
        wanted = {where[path]: abstract[key] for key, path in ((f"{i:05d}", p) for i, p in enumerate(paths))
                  if key in abstract and path in where}
        # orbax's non-strict restore pads or truncates an array of another shape: refuse that here
        meta = self._manager.item_metadata(step)["arrays"].tree
        changed = [f"{saved_paths[int(k)]} {tuple(meta[k].shape)} {meta[k].dtype} -> {tuple(v.shape)} {v.dtype}"
                   for k, v in wanted.items() if k in meta and (tuple(meta[k].shape) != tuple(v.shape)
                                                                 or meta[k].dtype != v.dtype)]
        if changed:
            raise StateMismatch(f"leaves changed shape or dtype since the checkpoint: {', '.join(changed[:3])}")
        restored = self._manager.restore(step, args=ocp.args.Composite(
            arrays=ocp.args.StandardRestore(wanted, strict=False)))["arrays"]
        back = {f"{i:05d}": restored[where[path]] for i, path in enumerate(paths) if where.get(path) in restored}
        missing = [path for i, path in enumerate(paths) if f"{i:05d}" in abstract and f"{i:05d}" not in back]
        if missing:
            log(f"{self.directory / str(step)}: {len(missing)} leaves of the state are not in the checkpoint and "
                f"keep their initial values: {', '.join(missing[:4])}{', …' if len(missing) > 4 else ''}")
            if any(isinstance(leaf, jax.ShapeDtypeStruct) for leaf in jax.tree.leaves(like)):
                if initial is None:
                    raise StateMismatch(f"{len(missing)} leaves are not in the checkpoint and the restore target is "
                                     "abstract: pass `initial` to give them values")
                like = initial()
        return _unflatten(like, back)

    def close(self) -> None:
        """Releases the manager's resources."""
        self._manager.close()


def _flatten(state: Any) -> tuple[list[str], dict[str, jax.Array]]:
    """Leaf paths (`jax.tree_util.keystr`) and the non-empty leaves keyed by position.

    orbax cannot store zero-size arrays (`mjx.Data` has several); they carry no data and are
    rebuilt from the restore target.
    """
    flat, _ = jax.tree_util.tree_flatten_with_path(state)
    paths = [jax.tree_util.keystr(path) for path, _ in flat]
    arrays = {f"{i:05d}": leaf for i, (_, leaf) in enumerate(flat) if leaf.size > 0}
    return paths, arrays


def _unflatten(like: Any, arrays: dict[str, jax.Array]) -> Any:
    """`like` with its non-empty leaves replaced by the restored `arrays` (an abstract
    zero-size leaf becomes an empty array)."""
    leaves, treedef = jax.tree.flatten(like)

    def leaf_at(i, leaf):
        if f"{i:05d}" in arrays:
            return arrays[f"{i:05d}"]
        if isinstance(leaf, jax.ShapeDtypeStruct):
            if leaf.size:
                raise ValueError(f"leaf {i} of the abstract restore target was not restored")
            return jnp.zeros(leaf.shape, leaf.dtype)
        return leaf

    return jax.tree.unflatten(treedef, [leaf_at(i, leaf) for i, leaf in enumerate(leaves)])
