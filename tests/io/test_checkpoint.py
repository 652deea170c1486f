"""Checkpoints: identical state after restore, fallback past a corrupted newest one, no pickle."""

from __future__ import annotations

import dataclasses
import functools
import pathlib

import jax
import numpy as np
import pytest

import hrljax
from hrljax.agents.td3 import TD3Config, make_train
from hrljax.io.checkpoint import Checkpointer, NoReadableCheckpoint

CONFIG = TD3Config(num_envs=2, total_steps=400, chunk_steps=100, learning_starts=50, batch_size=8,
                   buffer_size=256, actor_hidden=(8,), critic_hidden=(8,))


@functools.cache
def _trainer(normalise_obs: bool = False):
    """TD3 on PointMaze (MJX physics data in the state); with `normalise_obs` (observation
    statistics in the state) on a pure-JAX probe, whose chunk compiles in seconds, not ~50 s."""
    config = dataclasses.replace(CONFIG, normalise_obs=normalise_obs)
    return make_train(config, hrljax.make("probe_obs_action" if normalise_obs else "point_maze"))


def _assert_trees_equal(a, b):
    assert jax.tree.structure(a) == jax.tree.structure(b)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        assert x.dtype == y.dtype and x.shape == y.shape
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


@pytest.mark.parametrize("normalise_obs", [False, True])
def test_save_restore_gives_identical_state_and_next_action(tmp_path, normalise_obs):
    """Also with observation statistics in the state (`normalise_obs`), and without (None);
    and an MJX env's physics data (see `_trainer`)."""
    trainer = _trainer(normalise_obs)
    chunk = jax.jit(trainer.chunk)
    state, _ = chunk(trainer.init(jax.random.PRNGKey(0)))
    ckpt = Checkpointer(tmp_path / "ckpt")
    ckpt.save(1, state)
    step, restored = ckpt.restore(trainer.init(jax.random.PRNGKey(9)))
    assert step == 1
    _assert_trees_equal(state, restored)
    obs = state.env_state.obs
    np.testing.assert_array_equal(np.asarray(trainer.act(state, obs)), np.asarray(trainer.act(restored, obs)))
    # Continuing from the restored state is bit-for-bit the same run.
    _assert_trees_equal(chunk(state)[0], chunk(restored)[0])


def _corrupt(step_dir: pathlib.Path):
    files = [p for p in step_dir.rglob("*") if p.is_file()]
    assert files, f"no files under {step_dir}"
    for p in files:
        p.write_bytes(b"\x00garbage")


def test_corrupted_newest_falls_back_with_message(tmp_path):
    trainer = _trainer()
    s1 = trainer.init(jax.random.PRNGKey(0))
    s2 = s1.replace(steps=s1.steps + 7)
    ckpt = Checkpointer(tmp_path / "ckpt")
    ckpt.save(1, s1)
    ckpt.save(2, s2)
    _corrupt(tmp_path / "ckpt" / "2")
    messages = []
    step, restored = ckpt.restore(s1, log=messages.append)
    assert step == 1 and int(restored.steps) == int(s1.steps)
    assert len(messages) == 1 and "ckpt/2" in messages[0] and "ckpt/1" in messages[0]


def test_restore_of_a_named_step_gives_that_checkpoint_and_never_another(tmp_path):
    trainer = _trainer()
    s1 = trainer.init(jax.random.PRNGKey(0))
    states = {n: s1.replace(steps=s1.steps + n) for n in (1, 2, 3)}
    ckpt = Checkpointer(tmp_path / "ckpt")
    for n, state in states.items():
        ckpt.save(n, state)
    for strict in (True, False):
        step, restored = ckpt.restore(s1, strict=strict, step=2)
        assert step == 2 and int(restored.steps) == int(states[2].steps)
    with pytest.raises(NoReadableCheckpoint, match=r"no checkpoint 5 in .*ckpt \(saved: \[1, 2, 3\]\)"):
        ckpt.restore(s1, step=5)
    _corrupt(tmp_path / "ckpt" / "2")
    with pytest.raises(NoReadableCheckpoint, match="no readable checkpoint; tried: .*ckpt/2"):
        ckpt.restore(s1, step=2)


def test_no_readable_checkpoint_raises(tmp_path):
    trainer = _trainer()
    state = trainer.init(jax.random.PRNGKey(0))
    ckpt = Checkpointer(tmp_path / "ckpt")
    with pytest.raises(NoReadableCheckpoint, match="no checkpoint in"):
        ckpt.restore(state)
    ckpt.save(1, state)
    _corrupt(tmp_path / "ckpt" / "1")
    with pytest.raises(NoReadableCheckpoint, match="no readable checkpoint; tried: .*ckpt/1"):
        ckpt.restore(state)


def test_no_pickle_in_checkpoint_files(tmp_path):
    state = _trainer().init(jax.random.PRNGKey(0))
    ckpt = Checkpointer(tmp_path / "ckpt")
    ckpt.save(3, state)
    for p in (tmp_path / "ckpt").rglob("*"):
        if p.is_file():
            head = p.read_bytes()[:2]
            assert head[:1] != b"\x80", f"{p} looks like a pickle stream"


def test_restore_by_path_survives_a_new_state_field(tmp_path):
    """An evaluation (`strict=False`) of a run whose state has since gained a leaf: every saved
    leaf comes back by its path, the new one keeps its initial value and is named; a resume
    (strict) refuses; a leaf whose shape changed is still an error."""
    old = {"actor": {"w": np.arange(6.0, dtype=np.float32).reshape(2, 3)},
           "env": {"obstacle": np.float32([1.0, 2.0, 3.0]), "t": np.int32(7)}}
    ckpt = Checkpointer(tmp_path / "ckpt")
    ckpt.save(1, jax.tree.map(jax.numpy.asarray, old))
    like = {"actor": {"w": np.zeros((2, 3), np.float32)},
            "env": {"beside": np.bool_(False), "obstacle": np.zeros(3, np.float32), "t": np.int32(0)}}
    like = jax.tree.map(jax.numpy.asarray, like)
    messages = []
    step, got = ckpt.restore(like, log=messages.append, strict=False)
    assert step == 1
    np.testing.assert_array_equal(got["actor"]["w"], old["actor"]["w"])
    np.testing.assert_array_equal(got["env"]["obstacle"], old["env"]["obstacle"])
    assert int(got["env"]["t"]) == 7 and not bool(got["env"]["beside"])
    assert len(messages) == 1 and "['env']['beside']" in messages[0] and "1 leaves" in messages[0]
    with pytest.raises(NoReadableCheckpoint, match="structure differs"):
        ckpt.restore(like)
    reshaped = dict(like, actor={"w": jax.numpy.zeros((3, 2), jax.numpy.float32)})
    with pytest.raises(NoReadableCheckpoint, match=r"changed shape or dtype.*\['actor'\]\['w'\] \(2, 3\)"):
        ckpt.restore(reshaped, strict=False)


def test_restore_into_an_abstract_target(tmp_path):
    """`restore(jax.eval_shape(...), strict=False)` (what `hrljax.agents.runs.load_run` does,
    skipping the init's compile): saved leaves come back, a zero-size leaf (orbax stores none) is
    rebuilt empty; a leaf the checkpoint lacks takes its value from `initial`, and without
    `initial` the restore refuses, naming why."""
    saved = {"w": jax.numpy.arange(6.0).reshape(2, 3), "empty": jax.numpy.zeros((0, 4), jax.numpy.int32)}
    ckpt = Checkpointer(tmp_path / "ckpt")
    ckpt.save(2, saved)
    abstract = jax.eval_shape(lambda: saved)
    step, got = ckpt.restore(abstract, strict=False)
    assert step == 2
    _assert_trees_equal(saved, got)
    grown = dict(saved, new=jax.numpy.float32(5.0))
    step, got = ckpt.restore(jax.eval_shape(lambda: grown), strict=False, log=lambda _: None, initial=lambda: grown)
    _assert_trees_equal(grown, got)
    with pytest.raises(NoReadableCheckpoint, match="restore target is abstract: pass `initial`"):
        ckpt.restore(jax.eval_shape(lambda: grown), strict=False, log=lambda _: None)
