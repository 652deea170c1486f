"""`make video ENV=orchard RUN=<run dir>`: render a trained policy's episode to MP4 or GIF.

The episode runs under `jit` (MJX) and records `qpos` and the mocap poses per step; the
frames are then drawn on the host by MuJoCo's offscreen renderer from the same MJCF model. On a
CPU machine the renderer needs OSMesa (Debian `libosmesa6`, installed by `make setup`) and
`MUJOCO_GL=osmesa PYOPENGL_PLATFORM=osmesa` set before MuJoCo is imported (importing hrljax
sets both when no display is set, `hrljax.runtime.configure`). Without a working GL context `render` raises `NoGL`, whose message says what
to install or set, instead of a bare OpenGL traceback.

MP4 needs `imageio-ffmpeg` (a dependency); any other suffix is written by imageio/pillow
(`.gif`). The MP4 encoder runs `ffmpeg` as a child process; it is started from a fresh
process of the `spawn` start method (`write_frames`), never forked from a process that
runs JAX (JAX is multithreaded, and a fork of it can deadlock).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import multiprocessing
import os
import pathlib
import sys
from collections.abc import Callable

import jax
import numpy as np

from hrljax.agents.common.acting import WithMemory
from hrljax.agents.runs import first_instance, load_run, seed_policy
from hrljax.eval.episodes import episode_metrics


class NoGL(RuntimeError):
    """Offscreen rendering is not available on this machine (the message says why)."""


def _renderer(mj_model, height: int, width: int):
    import mujoco

    try:
        return mujoco.Renderer(mj_model, height, width)
    except Exception as err:  # noqa: BLE001  (GL failures come as many exception types)
        raise NoGL(
            f"MuJoCo offscreen rendering failed with MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}: {err}. "
            "On a CPU machine install OSMesa (`make setup` installs Debian libosmesa6) and set "
            "MUJOCO_GL=osmesa PYOPENGL_PLATFORM=osmesa before Python starts; with a GPU try MUJOCO_GL=egl."
        ) from err


def record_episode(env, policy: Callable, key: jax.Array, params=None, on_state: bool = False) -> dict:
    """One episode of `policy(obs, key) -> action` on the bare MJX `env`; host arrays
    `qpos` [T, nq], `mocap_pos` [T, nmocap, 3], `mocap_quat` [T, nmocap, 4] (T = its length)
    and its `metrics` sums. `params` (the env's sweepable parameters, e.g. a fixed scenario)
    and `on_state` as in `hrljax.eval.episodes.episode_metrics`."""
    def record(state, action, nxt):  # the state each step reaches
        return {"qpos": nxt.data.qpos, "mocap_pos": nxt.data.mocap_pos, "mocap_quat": nxt.data.mocap_quat}

    out = jax.jit(lambda k: episode_metrics(env, policy, k, 1, record=record, params=params, on_state=on_state))(key)
    out = jax.tree.map(lambda x: np.asarray(x[0]), out)
    T = int(out["length"])
    trace = {k: v[:T] for k, v in out.pop("trace").items()}
    return {**trace, "metrics": {k: float(v) for k, v in out.items()}}


def render(env, episode: dict, path: str | pathlib.Path, camera: str | int = -1, fps: int | None = None,
           height: int = 240, width: int = 320, max_frames: int | None = None) -> pathlib.Path:
    """Writes the recorded `episode` (its first `max_frames` steps if given) to `path`
    (`.mp4` or `.gif`) at `fps` (default: real time, 1/dt); returns the path."""
    import mujoco

    m = env.mj_model
    renderer = _renderer(m, height, width)
    data = mujoco.MjData(m)
    frames = []
    steps = list(zip(episode["qpos"], episode["mocap_pos"], episode["mocap_quat"]))[:max_frames]
    if not steps:
        raise ValueError("render: the episode has no steps to draw")
    for qpos, mpos, mquat in steps:
        data.qpos[:], data.mocap_pos[:], data.mocap_quat[:] = qpos, mpos, mquat
        mujoco.mj_forward(m, data)
        renderer.update_scene(data, camera=camera)
        frames.append(renderer.render().copy())
    renderer.close()
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_frames(path, np.stack(frames), fps or max(1, round(1.0 / env.dt)))
    return path


def _encode(path: str, frames: np.ndarray, fps: int) -> None:
    """Writes `frames` [T, H, W, 3] uint8 to `path` at `fps` (MP4 by imageio-ffmpeg, any
    other suffix by imageio/pillow)."""
    import imageio.v2 as imageio

    if pathlib.Path(path).suffix == ".mp4":
        imageio.mimwrite(path, list(frames), fps=fps, macro_block_size=8)
    else:
        imageio.mimwrite(path, list(frames), duration=1000.0 / fps, loop=0)


def write_frames(path: str | pathlib.Path, frames: np.ndarray, fps: int) -> None:
    """`_encode`; for MP4 in a child process of the `spawn` start method, because
    imageio-ffmpeg starts `ffmpeg` with a `preexec_fn` (so `subprocess` forks the calling
    process) and a fork of a process that runs JAX can deadlock (JAX warns so). The spawned
    child runs no JAX computation, so its fork is safe. A GIF starts no process and is written here."""
    if pathlib.Path(path).suffix != ".mp4":
        _encode(str(path), frames, fps)
        return
    with concurrent.futures.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        pool.submit(_encode, str(path), frames, fps).result()


def camera_of(mj_model, camera: str | None) -> str | int:
    """The camera to draw from: `camera` (a name in the model, or an index; -1 is MuJoCo's free
    camera), by default the model's first camera (the orchard's `overview`, the Panda's `side`,
    the Point envs' `top`), or the free camera when it has none. ValueError naming the
    model's cameras for one it does not have."""
    import mujoco

    names = [mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(mj_model.ncam)]
    if camera is None:
        return names[0] if names else -1
    if camera.lstrip("-").isdigit():
        index = int(camera)
        if -1 <= index < len(names):
            return index
    elif camera in names:
        return camera
    raise ValueError(f"camera {camera!r}: the model has {names or 'no cameras'} (or -1, the free camera)")


def default_suffix() -> str:
    """`".mp4"` when imageio-ffmpeg is installed (`make setup` installs it), else `".gif"`."""
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return ".gif"
    return ".mp4"


def policy_of(loaded) -> Callable:
    """The greedy `policy(obs, key)` of a loaded run's first seed (`hrljax.agents.runs.load_run`),
    or for a hierarchy that carries its goal (HIRO) a `WithMemory`
    (`hrljax.agents.runs.seed_policy`)."""
    params, policy = first_instance(loaded), seed_policy(loaded)
    if isinstance(policy, WithMemory):
        return policy.given(params)
    return lambda obs, key: policy(params, obs, key)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run", required=True, help="a run directory (runs/<env>/<algo>/<name>)")
    p.add_argument("--out", default=None, help="output file (default: <run>/video.mp4)")
    p.add_argument("--camera", default=None,
                   help="camera name or index in the MJCF, -1 for the free camera (default: the model's first camera)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)

    try:
        loaded = load_run(args.run)
    except (FileNotFoundError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if not hasattr(loaded.env, "mj_model"):
        print(f"error: env {loaded.env_name!r} is not an MJCF env; nothing to render", file=sys.stderr)
        return 2
    try:
        camera = camera_of(loaded.env.mj_model, args.camera)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    episode = record_episode(loaded.env, policy_of(loaded), jax.random.PRNGKey(args.seed))
    try:
        out = render(loaded.env, episode, args.out or pathlib.Path(args.run) / "video.mp4", camera=camera)
    except NoGL as err:
        print(f"error: {err}", file=sys.stderr)
        return 3
    print(f"wrote {out} ({len(episode['qpos'])} frames; {episode['metrics']})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
