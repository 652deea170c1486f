"""Where a trained goal-setting hierarchy goes: greedy episodes of a HIRO-family run on a Point
env drawn over the layout — the point's path, each manager goal (an arrow from where the goal
was set to the absolute target ``s + g``) and where the movable block ended.

``python -m experiments.hiro_paths RUN_DIR [--episodes 6] [--seed 0] [--out PNG]``

Reads a run directory of ``make train`` or ``experiments/hrl_point.py`` (``config.json`` and a
checkpoint), takes seed ``--seed`` of it, runs ``--episodes`` greedy episodes from the env's own
start distribution (key 5) and writes ``<run>/paths.png`` (or ``--out``); prints one line per
episode: reached the goal or not, steps, block displacement [m]. Used to see *why* a run fails —
a manager whose goals leave the maze, a worker that pushes the block the wrong way.
"""

from __future__ import annotations

import argparse
import pathlib

import jax
import jax.numpy as jnp
import numpy as np

from hrljax.agents.common.acting import EpisodeStats
from hrljax.agents.hrl.rollout import make_segment
from hrljax.envs.wrappers import TimeLimit, VmapWrapper
from hrljax.eval.runs import load_run, without_buffers


def rollout(run_dir: str, episodes: int, seed: int) -> dict:
    """Greedy segments of seed ``seed``: positions [episodes, steps, 2], goals set [episodes,
    segments, 2] and where they were set, block displacement [episodes, n_axes] at each end."""
    loaded = load_run(run_dir)
    if loaded.trainer.levels is None:
        raise ValueError(f"{run_dir}: {loaded.algo} is not a goal-setting hierarchy")
    env, levels, c = loaded.env, loaded.trainer.levels, loaded.config.segment_steps
    point = env.unwrapped
    if not hasattr(point, "layout"):
        raise ValueError(f"{run_dir}: {loaded.env_name} is not a Point env")
    seeds = int(jax.tree.leaves(loaded.state)[0].shape[0])
    if not 0 <= seed < seeds:
        raise ValueError(f"--seed {seed}: the run has seeds 0…{seeds - 1}")
    hs = jax.tree.map(lambda x: x[seed], without_buffers(loaded.state, batch_dims=1))
    stack = VmapWrapper(TimeLimit(env), episodes)
    run = hs.replace(env_state=stack.reset(jax.random.PRNGKey(5), None), episodes=EpisodeStats.create(episodes),
                     key=jax.random.PRNGKey(6), goal=jnp.zeros((episodes,) + hs.goal.shape[1:], hs.goal.dtype))
    segment = jax.jit(make_segment(levels.manager, levels.worker, stack, c, learn=False, fresh_goals=False))
    x0 = np.asarray(point.layout.start[:2])
    paths, goals, origins, alive = [], [], [], np.ones(episodes, bool)
    reached, length = np.zeros(episodes, bool), np.zeros(episodes, int)
    for _ in range(-(-env.episode_length // c)):
        obs = np.asarray(run.env_state.obs)
        run, (_, seg) = segment(run)
        live = np.where(alive[:, None], 1.0, np.nan)  # no arrows once an episode has ended
        origins.append(live * (x0 + obs[:, :2]))
        goals.append(live * (x0 + obs[:, :2] + np.asarray(seg.goal)))
        mask = np.asarray(seg.mask) * alive[:, None]
        paths.append(np.where(mask[..., None] > 0, x0 + np.asarray(seg.worker_obs)[..., :2], np.nan))
        length += mask.sum(1).astype(int)
        reached |= alive & (np.asarray(seg.terminal) > 0)
        alive &= np.asarray(seg.done) == 0
        if not alive.any():
            break
    block = np.asarray(run.env_state.data.qpos)[:, point._q_block] if len(point._q_block) else np.zeros((episodes, 0))
    return dict(layout=point.layout, path=np.concatenate(paths, 1), goal=np.stack(goals, 1),
                origin=np.stack(origins, 1), reached=reached, length=length, block=block)


def plot(res: dict, path: pathlib.Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hrljax.eval.plots import save_figure

    lay, n = res["layout"], len(res["reached"])
    cols = min(n, 3)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 3.2 * rows), squeeze=False)
    walls = lay.wall_mask()
    for e, ax in enumerate(axes.ravel()):
        if e >= n:
            ax.axis("off")
            continue
        for x in range(lay.width):
            for y in range(lay.height):
                if walls[x, y]:
                    ax.add_patch(plt.Rectangle((x, y), 1, 1, color="0.35"))
        gx, gy = lay.goal_cell
        ax.add_patch(plt.Rectangle((gx, gy), 1, 1, color="tab:green", alpha=0.3))
        if lay.block_cell is not None:
            bx, by = lay.block_cell
            ax.add_patch(plt.Rectangle((bx + 0.05, by + 0.05), 0.9, 0.9, fill=False, ls="--", color="tab:olive"))
            shift = np.zeros(2)
            for i, axis in enumerate(lay.block_axes):
                shift["xy".index(axis)] = res["block"][e, i]
            ax.add_patch(plt.Rectangle((bx + 0.05 + shift[0], by + 0.05 + shift[1]), 0.9, 0.9, color="tab:olive",
                                       alpha=0.5))
        p = res["path"][e]
        ax.plot(p[:, 0], p[:, 1], color="tab:orange", lw=1.2)
        for o, g in zip(res["origin"][e], res["goal"][e]):
            if np.isfinite(o).all():
                ax.annotate("", g, o, arrowprops=dict(arrowstyle="->", color="tab:blue", lw=0.8, alpha=0.7))
        ax.set(xlim=(-1, lay.width + 1), ylim=(-1, lay.height + 2), aspect="equal", xticks=[], yticks=[])
        ax.set_title(f"{'goal' if res['reached'][e] else 'no goal'}, {res['length'][e]} steps", fontsize=8)
    fig.suptitle(title, fontsize=9)
    save_figure(fig, path, dpi=110)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run_dir")
    p.add_argument("--episodes", type=int, default=6)
    p.add_argument("--seed", type=int, default=0, help="which of the run's vmapped seeds")
    p.add_argument("--out", default=None, help="PNG path (default <run_dir>/paths.png)")
    args = p.parse_args(argv)
    if args.episodes < 1:
        raise SystemExit(f"--episodes {args.episodes}: expected >= 1")
    res = rollout(args.run_dir, args.episodes, args.seed)
    out = pathlib.Path(args.out or pathlib.Path(args.run_dir) / "paths.png")
    plot(res, out, f"{args.run_dir} (seed {args.seed}); arrows: manager goals s + g; olive: block at the end")
    for e in range(args.episodes):
        print(f"episode {e}: {'reached the goal' if res['reached'][e] else 'no goal'} in {res['length'][e]} steps; "
              f"block moved {np.round(res['block'][e], 2).tolist()} m")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
