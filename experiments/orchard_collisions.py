"""Who runs into whom in the orchard? Every collision of the pipeline's agents, attributed.
→ ``benchmarks/orchard_collisions.{json,md}`` and ``benchmarks/plots/orchard_collisions.png``.

Issue 6 asks the trained HDDPG to collide less than a random policy "by a wide margin", and the
pipeline's table (``benchmarks/orchard.md``) says most of its collisions involve a walking human.
This replays the table's own episodes (the pipeline's evaluation key, ``--seeds`` × ``--episodes``
greedy episodes of each agent, so every sum here equals the table's) and records each step's
transition (:func:`hrljax.eval.episodes.seeds_episode_metrics` with ``record``). Each collision
(a contact that begins, the table's ``collisions``) is then described by:

* ``with`` — a walking human, or a static obstacle (a trunk or a crate, which only the robot can
  run into);
* for a human, who closed the gap at the step the contact began: the clearance between that
  human and the robot (platform and arm, :meth:`~hrljax.envs.orchard.orchard.OrchardEnv.human_clearance`)
  that the human's step closed, with the robot where it stood, against what the robot's motion
  (driving, turning, the arm) then closed (``human walked in`` when the human's share is the
  larger; both as speeds [m/s], ``mean_closing_mps``);
* ``platform still`` — the platform moved slower than :data:`STILL` [m/s];
* ``part`` — the platform (its collider within ``touch_margin`` of that human) or the arm;
* ``at the apple`` — the platform had arrived at its target apple (``base_reach``) before the step;
* ``worker`` — for HDDPG, HPPO and the rule, which frozen worker's action was executed (the
  executed action equals exactly one worker's: :func:`~hrljax.agents.hrl.select.ensemble_worker`).

It also counts **encounters**: collisions merged when the robot did not get clear in between. A
contact begins whenever the robot's clearance drops to ``touch_margin`` (1 cm) after a step above
it, so one long meeting can count many times: a walking human pushes the platform through the soft
contact, it is pushed a few centimetres clear for a step, and the human touches it again. An
onset begins a new encounter only if it is the episode's first or if, since the last step that
touched anything, the robot's clearance from every obstacle
(:meth:`~hrljax.envs.orchard.orchard.OrchardEnv.clearance`) exceeded :data:`RELEASE`; the
JSON gives the counts for each of :data:`RELEASES` as well.

    python -m experiments.orchard_collisions --runs-dir RUNS [--agents hddpg hppo ddpg ppo rule random]
        [--seeds 5] [--episodes 20] [--out benchmarks/orchard_collisions.json]

``RUNS`` holds a finished pipeline (``make train ENV=orchard ARGS="--runs-dir RUNS"``); the
trained agents are its newest finished runs, evaluated on the env each was trained on.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "orchard_collisions.json"
PLOT = ROOT / "benchmarks" / "plots" / "orchard_collisions.png"
AGENTS = ("hddpg", "hppo", "ddpg", "ppo", "rule", "random")
STILL = 0.05
"""Platform speed [m/s] below which it counts as standing still (the humans walk at 0.2–0.8)."""
RELEASE = 0.1
"""Clearance [m] the robot must reach from every obstacle before its next contact counts as a new
encounter (module docstring): ten times ``touch_margin``, more than a fastest human's step (8 cm)."""
RELEASES = (0.05, 0.1, 0.2)
"""The release clearances [m] whose encounter counts the JSON reports, to show how much the
count depends on :data:`RELEASE`."""


def transition_record(env, workers):
    """``record(state, action, next_state)`` for :func:`~hrljax.eval.episodes.seeds_episode_metrics`:
    the per-step quantities the module docstring lists, as float32 scalars (``xy`` [2])."""
    import jax.numpy as jnp

    from hrljax.agents.hrl.select import worker_action
    from hrljax.envs.orchard import OBS_BLOCKS
    from hrljax.envs.orchard import build_xml as X

    full = env.unwrapped
    q_base, dof_base = np.asarray(full._q_base[:2]), np.asarray(full._dof_base)
    margin = full.config.touch_margin
    base_touch_at = OBS_BLOCKS["base_avoid"][0] + 1

    def worker_index(obs, action):
        index = jnp.int32(-1)
        for k, w in enumerate(workers):
            mine = worker_action(w, obs, action.shape[-1])
            index = jnp.where((index < 0) & jnp.all(jnp.abs(mine - action) <= 1e-6), k, index)
        return index

    def record(state, action, nxt):
        def humans(st):
            return jnp.stack([st.info["human_x"], st.info["human_y"]], -1)

        before = full.human_clearance(state.data, humans(state))      # [humans] m, robot and humans before
        walked = full.human_clearance(state.data, humans(nxt))        # the humans moved, the robot not yet
        after = full.human_clearance(nxt.data, humans(nxt))           # both moved
        j = jnp.argmin(after)
        return {"collision": nxt.metrics["collision"], "human": nxt.metrics["human_collision"], "done": nxt.done,
                "speed": jnp.linalg.norm(nxt.data.qvel[dof_base]),
                "human_closing": (before[j] - walked[j]) / full.dt, "robot_closing": (walked[j] - after[j]) / full.dt,
                "platform_on_human": (jnp.linalg.norm(humans(nxt)[j] - nxt.data.qpos[q_base]) - X.BASE_RADIUS
                                      - X.HUMAN_RADIUS <= margin).astype(jnp.float32),
                "platform_touch": nxt.obs[base_touch_at], "at_apple": state.info["arrived"],
                "worker": worker_index(state.obs, action) if workers else jnp.int32(-1),
                "xy": nxt.data.qpos[q_base], "touching": nxt.metrics["touching"],
                "clear": full.clearance(nxt.data, nxt.info)}

    return record


def replay(name: str, runs_dir: str, seeds: int, episodes: int,
           env_set: tuple[str, ...] = ()) -> tuple[dict, dict, tuple[str, ...]]:
    """The table's episodes of agent ``name``: (episode sums [seeds, episodes], per-step trace
    [seeds, episodes, T, ...], worker names). ``env_set``: full-task config overrides (``k=v``)
    on top of a trained run's own, the same for every agent (a trained policy only needs the
    observation it was trained on)."""
    import jax

    import hrljax
    from hrljax.agents.hrl.pretrained import load_workers
    from hrljax.envs.orchard import WORKER_ORDER
    from hrljax.eval.episodes import episode_metrics, seeds_episode_metrics
    from hrljax.eval.runs import find_runs, load_run, seed_policy, without_buffers
    from hrljax.pipelines.orchard import EVAL_KEY, random_policy, rule_policy
    from hrljax.train import parse_overrides

    key = jax.random.PRNGKey(EVAL_KEY)
    if name in ("rule", "random"):
        env = hrljax.make("orchard", **parse_overrides(env_set))
        workers = load_workers(env, runs_dir) if name == "rule" else ()
        policy = rule_policy(env, runs_dir) if name == "rule" else random_policy(env)
        record = transition_record(env, workers)
        run = jax.jit(jax.vmap(lambda k: episode_metrics(env, policy, k, episodes, record=record)))
        out = run(jax.random.split(key, seeds))
    else:
        loaded = load_run(find_runs(runs_dir, "orchard", [name], finished=True)[0])
        env = hrljax.make("orchard", **{**parse_overrides(loaded.env_overrides), **parse_overrides(env_set)})
        workers = load_workers(env, runs_dir) if name in ("hddpg", "hppo") else ()
        state = without_buffers(loaded.state, batch_dims=1)
        record = transition_record(env, workers)
        policy = seed_policy(loaded)
        run = jax.jit(lambda st, k: seeds_episode_metrics(env, policy, st, k, episodes, record=record))
        out = run(state, key)
    out = jax.tree.map(np.asarray, out)
    trace = out.pop("trace")
    return out, trace, tuple(WORKER_ORDER) if workers else ()


def encounters(onset: np.ndarray, touching: np.ndarray, clear: np.ndarray, release: float) -> np.ndarray:
    """bool, ``onset``'s shape [..., T]: the onsets that begin an encounter — the episode's first
    contact, or one before which, since the last touching step, the robot's clearance ``clear``
    [..., T] [m] exceeded ``release`` at some step. ``touching`` [..., T]: a contact at step t
    (after its action)."""
    free = np.ones(onset.shape[:-1], bool)  # clear by more than `release` since the last contact
    out = np.zeros(onset.shape, bool)
    for t in range(onset.shape[-1]):
        out[..., t] = onset[..., t] & free
        free = np.where(touching[..., t] > 0, False, free | (clear[..., t] > release))
    return out


def attribute(sums: dict, trace: dict, worker_names: tuple[str, ...]) -> dict:
    """The collisions of one agent's trace, counted and described (module docstring)."""
    done = trace["done"]
    alive = np.concatenate([np.ones_like(done[..., :1]), np.cumprod(1.0 - done, -1)[..., :-1]], -1)
    onset = (trace["collision"] * alive) > 0
    human = onset & (trace["human"] > 0)
    static = onset & ~human
    n_episodes = done.shape[0] * done.shape[1]
    # every count below must be the pipeline table's: the trace is of the same episodes
    np.testing.assert_allclose(onset.sum(), sums["collision"].sum(), atol=1e-3)
    np.testing.assert_allclose(human.sum(), sums["human_collision"].sum(), atol=1e-3)

    def share(mask, of):
        n = int(of.sum())
        return float((mask & of).sum() / n) if n else float("nan")

    walked_in = trace["human_closing"] > trace["robot_closing"]
    still = trace["speed"] < STILL
    platform = trace["platform_on_human"] > 0
    at_apple = trace["at_apple"] > 0
    per_seed = lambda m: (m.sum((1, 2)) / done.shape[1]).tolist()  # noqa: E731
    meets = {r: encounters(onset, trace["touching"], trace["clear"], r) for r in sorted({RELEASE, *RELEASES})}
    row = {
        "episodes": n_episodes, "apples": float(sums["picked"].mean()),
        "collisions": float(onset.sum() / n_episodes), "collisions_per_seed": per_seed(onset),
        "encounters": float(meets[RELEASE].sum() / n_episodes), "encounters_per_seed": per_seed(meets[RELEASE]),
        "encounters_human": float((meets[RELEASE] & human).sum() / n_episodes),
        "encounters_by_release": {str(r): float(m.sum() / n_episodes) for r, m in meets.items()},
        "human": float(human.sum() / n_episodes), "static": float(static.sum() / n_episodes),
        "static_platform_share": share(trace["platform_touch"] > 0, static),
        "human_walked_in_share": share(walked_in, human),
        "human_platform_still_share": share(still, human),
        "human_walked_into_still_share": share(walked_in & still, human),
        "human_on_platform_share": share(platform, human),
        "human_at_apple_share": share(at_apple, human),
        "steps_at_apple_share": float((at_apple * alive).sum() / alive.sum()),
        "steps_still_share": float((still * alive).sum() / alive.sum()),
        "mean_closing_mps": {"human": float(trace["human_closing"][human].mean()) if human.any() else float("nan"),
                             "robot": float(trace["robot_closing"][human].mean()) if human.any() else float("nan")},
    }
    if worker_names:
        w = trace["worker"]
        row["worker_at_human_collision"] = {n: share(w == k, human) for k, n in enumerate(worker_names)}
        row["worker_at_static_collision"] = {n: share(w == k, static) for k, n in enumerate(worker_names)}
        row["worker_share_of_steps"] = {n: float(((w == k) * alive).sum() / alive.sum())
                                        for k, n in enumerate(worker_names)}
    xy = lambda m: np.round(trace["xy"][m].astype(np.float64), 3).tolist()  # noqa: E731  (mm: for the plot)
    row["onsets"] = {"human_walked_in": xy(human & walked_in), "robot_drove_in": xy(human & ~walked_in),
                     "static": xy(static)}
    return row


def markdown(rows: dict, meta: dict) -> str:
    """The tables of ``orchard_collisions.md``."""
    pct = lambda x: "–" if x != x else f"{100 * x:.0f} %"  # noqa: E731
    lines = ["# Orchard: who runs into whom (`python -m experiments.orchard_collisions`)", "",
             f"The pipeline table's episodes ({meta['seeds']} seeds × {meta['episodes']} greedy episodes, its "
             f"evaluation key), replayed with every step recorded; runs from `{meta['runs_dir']}`"
             + (f"; every agent on the full task with `{' '.join(meta['env_set'])}` (not retrained)"
                if meta.get("env_set") else "") + ". Per episode: "
             "collisions (contacts that begin), of them with a walking human or a static obstacle (trunk, crate). "
             "The shares describe the human collisions at the step each began: the human closed more of the gap "
             f"than the robot's motion (`walked in`), the platform was still (< {STILL} m/s), both, the platform's own "
             "collider touched the human (else the arm), the platform had arrived at its apple. "
             f"`encounters`: collisions merged unless the robot got more than {RELEASE} m clear of every obstacle "
             "in between (one meeting, however often the contact flickers; with humans in brackets).", "",
             "| agent | apples | collisions | encounters | with humans | static | walked in | platform still "
             "| walked into a still platform | platform (not arm) | at the apple | steps at the apple |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        lines.append(f"| {name} | {r['apples']:.2f} | {r['collisions']:.2f} | "
                     f"{r['encounters']:.2f} ({r['encounters_human']:.2f}) | {r['human']:.2f} | {r['static']:.2f} | "
                     f"{pct(r['human_walked_in_share'])} | {pct(r['human_platform_still_share'])} | "
                     f"{pct(r['human_walked_into_still_share'])} | {pct(r['human_on_platform_share'])} | "
                     f"{pct(r['human_at_apple_share'])} | {pct(r['steps_at_apple_share'])} |")
    selectors = {n: r for n, r in rows.items() if "worker_at_human_collision" in r}
    if selectors:
        names = list(next(iter(selectors.values()))["worker_share_of_steps"])
        lines += ["", "Which worker acted, for the agents that select among the four frozen workers: share of all "
                  "steps, of the steps a human collision began, of those a static one began.", "",
                  "| agent | " + " | ".join(f"{n} (steps / human / static)" for n in names) + " |",
                  "|---|" + "---|" * len(names)]
        for name, r in selectors.items():
            cells = [f"{pct(r['worker_share_of_steps'][n])} / {pct(r['worker_at_human_collision'][n])} / "
                     f"{pct(r['worker_at_static_collision'][n])}" for n in names]
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot(rows: dict, path: pathlib.Path) -> pathlib.Path:
    """Where each collision began, one top-down panel per agent, on the nominal orchard layout."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hrljax.envs.orchard.orchard import LANE_X, ROW_Y, TREE_X
    from hrljax.eval.plots import save_figure

    cols = min(3, len(rows))
    n_rows = -(-len(rows) // cols)
    fig, axes = plt.subplots(n_rows, cols, figsize=(3.6 * cols, 2.6 * n_rows + 0.5), sharex=True, sharey=True,
                             squeeze=False)
    style = {"human_walked_in": ("tab:orange", "a human walked in"), "robot_drove_in": ("tab:red", "robot drove into a human"),
             "static": ("0.4", "trunk or crate")}
    for ax in axes.flat[len(rows):]:
        ax.set_visible(False)
    for ax, (name, r) in zip(axes.flat, rows.items()):
        for x in TREE_X:
            for y in (-ROW_Y, ROW_Y):
                ax.add_patch(plt.Circle((x, y), 0.25, color="tab:green", alpha=0.3))
        ax.axvline(LANE_X[0], color="0.8", lw=0.8, ls="--")
        for kind, (color, label) in style.items():
            xy = np.asarray(r["onsets"][kind]).reshape(-1, 2)
            ax.scatter(xy[:, 0], xy[:, 1], s=9, color=color, label=label, alpha=0.7)
        ax.set_title(f"{name}: {r['collisions']:.2f}/episode", fontsize=9)
        ax.set_xlim(-1.5, 8.5)
        ax.set_ylim(-2.6, 2.6)
        ax.set_aspect("equal")
    for ax in axes[-1]:
        ax.set_xlabel("x [m]")
    for ax in axes[:, 0]:
        ax.set_ylabel("y [m]")
    axes[0, 0].legend(fontsize=6, loc="lower left")
    fig.suptitle("Where collisions began (platform centre; trunks nominal)", fontsize=9)
    return save_figure(fig, path)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs-dir", default="runs")
    p.add_argument("--agents", nargs="+", default=list(AGENTS), choices=AGENTS)
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--env-set", nargs="*", default=[], metavar="K=V",
                   help="full-task env overrides for every agent, e.g. humans_yield=true (the trained "
                        "agents are not retrained)")
    p.add_argument("--out", default=str(OUT))
    p.add_argument("--plot", default=str(PLOT))
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    from tqdm import tqdm

    t0, rows = time.time(), {}
    for name in tqdm(args.agents, desc="orchard collisions", unit="agent", disable=args.no_progress):
        sums, trace, workers = replay(name, args.runs_dir, args.seeds, args.episodes, tuple(args.env_set))
        rows[name] = attribute(sums, trace, workers)
    meta = {"seeds": args.seeds, "episodes": args.episodes, "runs_dir": args.runs_dir, "still_mps": STILL,
            "release_m": RELEASE,
            "env_set": list(args.env_set),
            "wall_s": time.time() - t0,
            "command": "python -m experiments.orchard_collisions " + " ".join(sys.argv[1:] if argv is None else argv)}
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"meta": meta, "agents": rows}, indent=1) + "\n")
    out.with_suffix(".md").write_text(markdown(rows, meta))
    plot(rows, pathlib.Path(args.plot))
    print(out.with_suffix(".md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
