"""Fault injection on whole training runs, in a temporary directory: a flipped bit, a truncated
file, SIGKILL inside a save, a second writer, a full disk (a patched writer here; a real small
filesystem in the slow suite). Each run is TD3 on the two-step probe (tiny networks, 6 chunks
of 100 steps), so the faults, not the training, take the time. The same faults on single
pieces (a checkpointer, a logger, a lock) are in tests/io."""

from __future__ import annotations

import errno
import json
import os
import pathlib
import shutil
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest

import hrljax
from hrljax.agents.td3 import make_train
from hrljax.io.checkpoint import Checkpointer
from hrljax.io.errors import DiskFull
from hrljax.io.manifest import MANIFEST
from hrljax.runner import train
from hrljax.train import main, parse
from tests.io import HOLD, LOCK_PY

ROOT = pathlib.Path(__file__).resolve().parents[1]
SMALL = ["--env", "probe_two_step", "--algo", "td3", "--num-envs", "2", "--total-steps", "600",
         "--chunk-steps", "100", "--learning-starts", "50", "--batch-size", "8", "--buffer-size", "128",
         "--actor-hidden", "8", "--critic-hidden", "8", "--eval-every", "2", "--eval-episodes", "2",
         "--checkpoint-every", "1", "--max-checkpoints", "6", "--no-progress"]


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    """An uninterrupted run (its directory), never touched by a fault."""
    return train(*parse([*SMALL, "--runs-dir", str(tmp_path_factory.mktemp("straight"))]), log=lambda _: None)


def _like():
    run, agent = parse(SMALL)
    return jax.vmap(make_train(agent, hrljax.make("probe_two_step")).init)(jax.random.split(jax.random.PRNGKey(0), 1))


def _final(run_dir: pathlib.Path):
    ckpt = Checkpointer(run_dir / "checkpoints")
    try:
        return ckpt.restore(_like(), log=lambda _: None)
    finally:
        ckpt.close()


def _assert_same_final(a: pathlib.Path, b: pathlib.Path):
    (sa, xa), (sb, xb) = _final(a), _final(b)
    assert sa == sb == 6
    for x, y in zip(jax.tree.leaves(xa), jax.tree.leaves(xb)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def _steps(run_dir: pathlib.Path) -> list[float]:
    return [json.loads(line)["steps"] for line in (run_dir / "metrics.jsonl").read_text().splitlines()]


def _interrupted(straight: pathlib.Path, tmp_path: pathlib.Path, newest: int = 5) -> pathlib.Path:
    """A copy of the straight run as a process killed right after saving chunk `newest` leaves
    it: checkpoints up to `newest`, every metrics row up to chunk 6
    (rows logged after the last checkpoint are what a resume must drop)."""
    run_dir = tmp_path / "probe_two_step" / "td3" / "run"
    shutil.copytree(straight, run_dir)
    for step_dir in (run_dir / "checkpoints").iterdir():
        if int(step_dir.name) > newest:
            shutil.rmtree(step_dir)
    return run_dir


def _largest(step_dir: pathlib.Path) -> pathlib.Path:
    return max((p for p in step_dir.rglob("*") if p.is_file() and p.name != MANIFEST), key=lambda p: p.stat().st_size)


def _resume(run_dir: pathlib.Path, capsys, *extra) -> tuple[int, list[str]]:
    code = main([*SMALL, "--runs-dir", str(run_dir.parents[2]), "--resume", str(run_dir), *extra])
    return code, [line for line in capsys.readouterr().err.splitlines() if line.strip()]


def test_bit_flip_falls_back_continues_and_ends_equal_to_an_uninterrupted_run(straight, tmp_path, capsys):
    run_dir = _interrupted(straight, tmp_path)
    target = _largest(run_dir / "checkpoints" / "5")
    data = bytearray(target.read_bytes())
    data[len(data) // 2] ^= 0x01  # one bit; the file keeps its size
    target.write_bytes(bytes(data))
    code, err = _resume(run_dir, capsys)
    assert code == 0, err
    assert len(err) == 3, err  # the bad checkpoint, the resume, the dropped rows
    assert "checkpoints/5 is unreadable (ManifestMismatch:" in err[0] and "SHA-256" in err[0]
    assert "moved it to 5.unreadable; restored the previous one" in err[0] and err[0].endswith("checkpoints/4")
    assert "resumed" in err[1] and "dropped 2 rows past step 400" in err[2]
    assert (run_dir / "checkpoints" / "5.unreadable").is_dir()
    assert _steps(run_dir) == [100, 200, 300, 400, 500, 600]
    _assert_same_final(run_dir, straight)


@pytest.mark.parametrize("verbose", [False, True], ids=["quiet", "verbose"])
def test_truncated_newest_falls_back_in_one_line_and_never_logs_a_step_twice(straight, tmp_path, capsys, verbose):
    run_dir = _interrupted(straight, tmp_path)
    target = _largest(run_dir / "checkpoints" / "5")
    os.truncate(target, target.stat().st_size // 2)
    code, err = _resume(run_dir, capsys, *(["--verbose"] if verbose else []))
    assert code == 0, err
    traceback = [line for line in err if line.startswith("Traceback (most recent call last)")]
    if verbose:  # the traceback first, then the same one line as without --verbose
        assert len(traceback) == 1 and len(err) > 4 and "ManifestMismatch" in err[-4], err
        err = err[-3:]
    assert not traceback or verbose
    assert len(err) == 3 and "checkpoints/5 is unreadable" in err[0] and "has " in err[0], err
    assert sorted(p.name for p in (run_dir / "checkpoints").iterdir())[-3:] == ["5", "5.unreadable", "6"]
    assert _steps(run_dir) == [100, 200, 300, 400, 500, 600]
    _assert_same_final(run_dir, straight)


KILL_IN_SAVE = textwrap.dedent("""
    import os, signal, sys
    import orbax.checkpoint._src.path.atomicity as atomicity
    import hrljax.io.checkpoint as checkpoint
    from hrljax.train import main

    where, step = sys.argv[1], sys.argv[2]
    if where == "orbax":  # after orbax wrote the temporary folder, before its rename commits it
        finalize = atomicity.AtomicRenameTemporaryPath.finalize
        async def killing_finalize(self):
            if self._final_path.name == step:
                os.kill(os.getpid(), signal.SIGKILL)
            return await finalize(self)
        atomicity.AtomicRenameTemporaryPath.finalize = killing_finalize
    else:  # after orbax committed, before the manifest
        write = checkpoint.write_manifest
        def killing_write(folder):
            if os.path.basename(str(folder)) == step:
                os.kill(os.getpid(), signal.SIGKILL)
            return write(folder)
        checkpoint.write_manifest = killing_write
    sys.exit(main(sys.argv[3:]))
""")


@pytest.mark.parametrize("where", ["orbax", pytest.param("manifest", marks=pytest.mark.slow)])
def test_sigkill_during_a_save_leaves_a_run_that_resumes(straight, tmp_path, capsys, where):
    runs = tmp_path / "runs"
    proc = subprocess.run([sys.executable, "-c", KILL_IN_SAVE, where, "3", *SMALL, "--runs-dir", str(runs)],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == -9, proc.stderr
    (run_dir,) = (runs / "probe_two_step" / "td3").iterdir()
    names = sorted(p.name for p in (run_dir / "checkpoints").iterdir())
    assert names[:2] == ["1", "2"] and (any(".orbax-checkpoint-tmp" in n for n in names) if where == "orbax"
                                        else names[2:] == ["3"]), names
    code, err = _resume(run_dir, capsys)
    assert code == 0, err
    assert any("checkpoints/3 carries no manifest" in line for line in err) == (where == "manifest"), err
    assert any("never committed" in line for line in err) == (where == "orbax"), err
    assert not any(".orbax-checkpoint-tmp" in p.name for p in (run_dir / "checkpoints").iterdir())
    assert _steps(run_dir) == [100, 200, 300, 400, 500, 600]
    _assert_same_final(run_dir, straight)


def test_second_process_on_a_locked_run_exits_nonzero_naming_the_holder(straight, tmp_path, capsys):
    run_dir = _interrupted(straight, tmp_path)
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(run_dir), str(LOCK_PY)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        code, err = _resume(run_dir, capsys)
    finally:
        holder.kill()
        holder.wait()
    assert code == 3
    assert f"is in use by process {holder.pid} on" in err[-1], err
    assert sorted(p.name for p in (run_dir / "checkpoints").iterdir()) == ["1", "2", "3", "4", "5"]  # untouched


def _disk_full(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


def test_disk_full_during_a_save_is_a_clear_error_and_keeps_the_previous_checkpoints(
        straight, tmp_path, capsys, monkeypatch):
    run_dir = _interrupted(straight, tmp_path, newest=2)

    def full(self, step, *args, **kwargs):  # tensorstore reports a failed write as ValueError text
        raise ValueError(f"Error writing checkpoint {step}: [Errno 28] No space left on device")

    monkeypatch.setattr("orbax.checkpoint.CheckpointManager.save", full)
    code, err = _resume(run_dir, capsys)
    assert code == 4, err
    assert "error: no space left on device writing checkpoint 3" in err[-1], err
    assert "checkpoints [1, 2] are intact" in err[-1] and "MiB free" in err[-1]
    assert sorted(p.name for p in (run_dir / "checkpoints").iterdir()) == ["1", "2"]
    monkeypatch.undo()
    code, err = _resume(run_dir, capsys)  # space freed: the run goes on from chunk 2
    assert code == 0 and _steps(run_dir) == [100, 200, 300, 400, 500, 600], err
    _assert_same_final(run_dir, straight)


def test_disk_full_writing_metrics_names_the_file(tmp_path, monkeypatch):
    from hrljax.io.logging import RunLogger

    logger = RunLogger(tmp_path, 100, progress=False)
    monkeypatch.setattr(logger, "_metrics", type("Full", (), {"write": _disk_full, "close": lambda self: None})())
    with pytest.raises(DiskFull, match=r"metrics row of step 100 \(.*metrics.jsonl; .* MiB free\)"):
        logger.log(100, {"x": 1.0})
    logger.close()


@pytest.mark.slow
def test_three_resumes_from_one_checkpoint_keep_one_row_per_step(straight, tmp_path, capsys):
    """End to end; tests/io/test_run_records.py checks the same on the logger alone, quickly."""
    run_dir = _interrupted(straight, tmp_path, newest=3)
    keep = tmp_path / "keep"
    shutil.copytree(run_dir / "checkpoints", keep)
    for _ in range(3):
        shutil.rmtree(run_dir / "checkpoints")
        shutil.copytree(keep, run_dir / "checkpoints")
        code, err = _resume(run_dir, capsys)
        assert code == 0 and _steps(run_dir) == [100, 200, 300, 400, 500, 600], err
    _assert_same_final(run_dir, straight)


def _mount_small_fs(path: pathlib.Path, megabytes: float) -> bool:
    path.mkdir(parents=True, exist_ok=True)
    if os.geteuid() != 0 or shutil.which("mount") is None:
        return False
    size = f"{int(megabytes * 1024)}k"
    return subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                          capture_output=True).returncode == 0


@pytest.mark.slow
def test_a_real_full_filesystem_gives_the_clear_error_and_keeps_the_previous_checkpoints(straight, tmp_path, capsys):
    """A tmpfs with room for the run's records and about two and a half checkpoints (root only;
    tmpfs counts whole 4 KiB pages per file)."""
    def pages(files):
        return sum(-(-p.stat().st_size // 4096) * 4096 for p in files if p.is_file())

    per_checkpoint = pages((straight / "checkpoints" / "1").rglob("*"))
    records = pages(p for p in straight.rglob("*") if "checkpoints" not in p.relative_to(straight).parts)
    small = tmp_path / "small"
    if not _mount_small_fs(small, (2.5 * per_checkpoint + 2 * records + 64 * 1024) / 2**20):
        pytest.skip("needs root and tmpfs to mount a small filesystem")
    try:
        code = main([*SMALL, "--runs-dir", str(small)])
        err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
        assert code == 4 and "error: no space left on device writing" in err[-1], err
        (run_dir,) = (small / "probe_two_step" / "td3").iterdir()
        steps = sorted(int(p.name) for p in (run_dir / "checkpoints").iterdir())
        assert steps and all(".orbax-checkpoint-tmp" not in p.name for p in (run_dir / "checkpoints").iterdir())
        assert _final(run_dir)[0] == steps[-1]
    finally:
        subprocess.run(["umount", str(small)], check=False)
