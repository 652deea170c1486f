"""Manifests, set-aside fallback, disk-full saves, metrics truncation and the run lock, each on
its own piece (small pytrees, no training; tests/test_faults.py runs the same faults end to end)."""

from __future__ import annotations

import errno
import json
import os
import pathlib
import subprocess
import sys

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hrljax.io.checkpoint import Checkpointer, NoReadableCheckpoint
from hrljax.io.errors import DiskFull, is_disk_full
from hrljax.io.lock import LOCK_FILE, RunLock, RunLocked
from hrljax.io.logging import RunLogger, truncate_metrics
from hrljax.io.manifest import MANIFEST, ManifestMismatch, verify_manifest, write_manifest
from tests.io import HOLD, LOCK_PY

STATE = {"w": jnp.arange(512.0).reshape(16, 32), "b": jnp.ones(3, jnp.int32), "empty": jnp.zeros((0, 2))}


def _state(n: int):
    return {k: v + n for k, v in STATE.items()}


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A checkpoint folder with its manifest (read-only use: tests copy it)."""
    ckpt = Checkpointer(tmp_path_factory.mktemp("saved") / "ckpt")
    ckpt.save(1, _state(1))
    ckpt.close()
    return ckpt.directory / "1"


@settings(max_examples=30, deadline=None)
@given(data=st.data())
def test_any_flipped_bit_in_any_file_fails_the_manifest(saved, tmp_path_factory, data):
    files = sorted(p for p in saved.rglob("*") if p.is_file() and p.name != MANIFEST)
    target = data.draw(st.sampled_from(files), label="file")
    size = target.stat().st_size
    offset = data.draw(st.integers(0, size - 1), label="byte")
    bit = data.draw(st.integers(0, 7), label="bit")
    original = target.read_bytes()
    flipped = bytearray(original)
    flipped[offset] ^= 1 << bit
    try:
        target.write_bytes(bytes(flipped))
        with pytest.raises(ManifestMismatch, match=f"{target.relative_to(saved).as_posix()} does not match its SHA-256"):
            verify_manifest(saved)
    finally:
        target.write_bytes(original)
    assert verify_manifest(saved)


def test_manifest_names_a_missing_or_truncated_file_and_a_broken_manifest(tmp_path):
    (tmp_path / "a").write_bytes(b"x" * 100)
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "b").write_bytes(b"y")
    write_manifest(tmp_path)
    assert verify_manifest(tmp_path) and not verify_manifest(tmp_path / "d")  # no manifest: False
    os.truncate(tmp_path / "a", 50)
    with pytest.raises(ManifestMismatch, match="a has 50 bytes, its manifest says 100"):
        verify_manifest(tmp_path)
    (tmp_path / "a").write_bytes(b"x" * 100)
    (tmp_path / "d" / "b").unlink()
    with pytest.raises(ManifestMismatch, match="d/b is missing"):
        verify_manifest(tmp_path)
    (tmp_path / MANIFEST).write_text('{"format": 1, "algorithm": "sha256"')
    with pytest.raises(ManifestMismatch, match="is not a readable manifest"):
        verify_manifest(tmp_path)


def test_resume_sets_the_unreadable_aside_and_saves_that_step_again(tmp_path):
    ckpt = Checkpointer(tmp_path / "ckpt", max_to_keep=3)
    for n in (1, 2, 3):
        ckpt.save(n, _state(n))
    (tmp_path / "ckpt" / "3" / "paths" / "metadata").write_text("[]")
    messages = []
    step, got = ckpt.restore(STATE, log=messages.append, move_aside=True)
    assert step == 2 and int(got["b"][0]) == 3
    assert len(messages) == 1 and "ckpt/3 is unreadable (ManifestMismatch:" in messages[0]
    assert "moved it to 3.unreadable; restored the previous one" in messages[0]
    assert ckpt.steps() == [1, 2]
    for n in (3, 4):  # the step saves again; the set-aside folder is not a checkpoint for max_to_keep
        ckpt.save(n, _state(n))
    assert ckpt.steps() == [2, 3, 4] and (tmp_path / "ckpt" / "3.unreadable").is_dir()
    assert int(ckpt.restore(STATE)[1]["b"][0]) == 5


def test_a_structure_change_is_never_set_aside(tmp_path):
    ckpt = Checkpointer(tmp_path / "ckpt")
    ckpt.save(1, _state(1))
    with pytest.raises(NoReadableCheckpoint, match="structure differs"):
        ckpt.restore({"w": STATE["w"]}, log=lambda _: None, move_aside=True)
    assert ckpt.steps() == [1] and not list((tmp_path / "ckpt").glob("*.unreadable*"))


def test_verbose_logs_the_traceback_else_one_line(tmp_path):
    ckpt = Checkpointer(tmp_path / "ckpt")
    ckpt.save(1, _state(1))
    ckpt.save(2, _state(2))
    (tmp_path / "ckpt" / "2" / MANIFEST).unlink()
    (tmp_path / "ckpt" / "2" / "paths" / "metadata").write_text("{not json")
    quiet, loud = [], []
    ckpt.restore(STATE, log=quiet.append)
    ckpt.restore(STATE, log=loud.append, verbose=True)
    assert all("\n" not in m for m in quiet) and len(quiet) == 2
    assert any(m.startswith("Traceback (most recent call last)") for m in loud)


def test_a_checkpoint_without_manifest_restores_with_a_one_line_note(tmp_path):
    ckpt = Checkpointer(tmp_path / "ckpt")
    ckpt.save(1, _state(1))
    (tmp_path / "ckpt" / "1" / MANIFEST).unlink()
    messages = []
    step, got = ckpt.restore(STATE, log=messages.append)
    assert step == 1 and int(got["b"][0]) == 2
    assert messages == [f"checkpoint {tmp_path / 'ckpt' / '1'} carries no manifest (saved before manifests, or "
                        "killed before its manifest was written): restoring it unverified"]


def test_disk_full_at_the_manifest_removes_the_step_and_keeps_the_others(tmp_path, monkeypatch):
    ckpt = Checkpointer(tmp_path / "ckpt")
    ckpt.save(1, _state(1))
    ckpt.save(2, _state(2))

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr("hrljax.io.manifest.write_whole", full)
    with pytest.raises(DiskFull, match=r"writing checkpoint 3 \(.*ckpt/3; .* MiB free\); checkpoints \[1, 2\] are intact"):
        ckpt.save(3, _state(3))
    assert sorted(p.name for p in (tmp_path / "ckpt").iterdir()) == ["1", "2"]
    monkeypatch.undo()
    assert ckpt.restore(STATE)[0] == 2
    ckpt.save(3, _state(3))
    assert ckpt.steps() == [1, 2, 3]


def test_is_disk_full_reads_errno_and_wrapped_text():
    assert is_disk_full(OSError(errno.ENOSPC, "x")) and is_disk_full(OSError(errno.EDQUOT, "x"))
    try:
        try:
            raise OSError(errno.ENOSPC, "No space left on device")
        except OSError as inner:
            raise RuntimeError("write failed") from inner
    except RuntimeError as outer:
        assert is_disk_full(outer)
    assert is_disk_full(ValueError("DATA_LOSS: Error writing ...: No space left on device"))
    assert not is_disk_full(OSError(errno.EACCES, "Permission denied")) and not is_disk_full(ValueError("bad"))


def _rows(run_dir: pathlib.Path) -> list[int]:
    return [json.loads(line)["steps"] for line in (run_dir / "metrics.jsonl").read_text().splitlines()]


def test_three_resumes_from_one_step_keep_one_row_per_step(tmp_path):
    logger = RunLogger(tmp_path, 600, progress=False)
    for steps in range(100, 700, 100):
        logger.log(steps, {"loss": steps / 100})
    logger.close()
    for _ in range(3):  # each resume from step 300 logs 400..600 again
        messages = []
        logger = RunLogger(tmp_path, 600, initial_steps=300, progress=False, log=messages.append)
        assert messages == [f"{tmp_path / 'metrics.jsonl'}: dropped 3 rows past step 300 (logged after the checkpoint "
                            "this run resumes from)"]
        for steps in range(400, 700, 100):
            logger.log(steps, {"loss": steps / 100})
        logger.close()
    assert _rows(tmp_path) == [100, 200, 300, 400, 500, 600]


def test_truncate_drops_a_line_cut_by_a_kill(tmp_path):
    path = tmp_path / "metrics.jsonl"
    path.write_text('{"steps": 100, "x": 1}\n{"steps": 200, "x": 2}\n{"steps": 30')
    assert truncate_metrics(path, 200) == 1
    assert path.read_text() == '{"steps": 100, "x": 1}\n{"steps": 200, "x": 2}\n'
    assert truncate_metrics(path, 200) == 0 and truncate_metrics(tmp_path / "none.jsonl", 5) == 0




def test_lock_refuses_a_second_process_and_takes_over_a_stale_one(tmp_path):
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(tmp_path), str(LOCK_PY)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(RunLocked, match=f"is in use by process {holder.pid} on .*; lock file .*{LOCK_FILE}"):
            RunLock(tmp_path)
    finally:
        holder.kill()
        holder.wait()
    assert json.loads((tmp_path / LOCK_FILE).read_text())["pid"] == holder.pid  # left behind: stale
    messages = []
    with RunLock(tmp_path, log=messages.append):
        assert json.loads((tmp_path / LOCK_FILE).read_text())["pid"] == os.getpid()
        assert len(messages) == 1 and f"took over a stale lock of process {holder.pid}" in messages[0]
        assert "no longer running" in messages[0]
        with RunLock(tmp_path):  # the same process again: shares the lock
            pass
        assert json.loads((tmp_path / LOCK_FILE).read_text())["pid"] == os.getpid()
    assert (tmp_path / LOCK_FILE).read_text() == ""
    with RunLock(tmp_path, log=messages.append):  # released cleanly: no stale note
        pass
    assert len(messages) == 1


def test_checkpoint_restores_equal_after_manifest_round_trip(tmp_path):
    ckpt = Checkpointer(tmp_path / "ckpt")
    ckpt.save(7, _state(7))
    assert verify_manifest(tmp_path / "ckpt" / "7")
    step, got = ckpt.restore(STATE)
    assert step == 7
    for k in STATE:
        np.testing.assert_array_equal(np.asarray(got[k]), np.asarray(_state(7)[k]))
