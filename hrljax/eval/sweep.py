"""Safety, security and generalisation sweeps (the HRL adversarial study §2.3–3.5, docs/studies/hrl.md).

`python -m hrljax.eval.sweep --env point_push [--agents td3 hiro] [--episodes 100]` (`make
sweep ENV=point_push AGENTS="td3 hiro"`) evaluates the newest trained run of every agent found
under `runs/<env>/` (`hrljax.io.runs`) and writes tidy JSON rows and PNG figures. It
asks XLA for one CPU device per core (`hrljax.runtime.use_host_devices`), so each point's
episodes are split over the cores.

A sweep is a few **families**, each one compiled program `jit(vmap_instances(vmap_points(
evaluate)))` over a grid of points × trained instances × episodes; a point's values (ε and the
dependency type, ε and targeted-or-not, or the env's scale and start range) are traced, so the
whole grid of a family compiles once:

==================  =========================================  ==============================
family              points                                     who
==================  =========================================  ==============================
`noise`           ε × dependency types 1–4 (flat: ε)          every agent
`fgsm_manager`    ε × {targeted, non-targeted}, from manager  hierarchies with a learned manager
`fgsm_worker`     ε × {targeted, non-targeted}, from worker   hierarchies; flat agents ("agent")
                    (non-targeted only where the network's `Heads` allow)
`env`             scale s (at d = 0.1), start range d (s = 4)  envs with those parameters
==================  =========================================  ==============================

FGSM perturbations are generated from one level and applied to the observation both levels
see (the views are one array); random noise goes to the views by the dependency type
(`hrljax.attacks.dependency_views`). Noise at step t is drawn from `fold_in(key,
t)`-derived keys, so the manager's decision and the worker's step at the same t see the same
draw, every point uses the same episode starts (common random numbers), and a sweep is
deterministic for a given seed (and `block`: programs of other shapes may round differently).
At ε = 0 every attack is the identity, so that point is the clean evaluation (the same episodes;
returns equal to float32 rounding).

Rows (one per agent × instance × point): `env, agent, instance, attack (noise,
fgsm_targeted, fgsm_untargeted, scale, start_range), level (agent, both, manager, worker),
type (1–4 or null), param (eps, scale, start_range), value, mean_return, success_rate,
episodes`. Action-as-goal agreement (the HRL adversarial study §3.5) does not apply: no hrljax hierarchy uses
actions as goals.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

import hrljax
from hrljax.agents.common.acting import EvalResult, evaluate
from hrljax.agents.runs import LoadedRun, load_run, without_buffers
from hrljax.attacks import TYPES, Heads, dependency_views, fgsm_attack, make_noise
from hrljax.eval.plots import plot_sweep
from hrljax.io.cache import enable_compilation_cache
from hrljax.io.runs import find_runs
from hrljax.runtime import use_host_devices

EPSILONS = tuple(round(0.02 * i, 2) for i in range(10))
"""Default budgets ε: 0 … 0.18 in steps of 0.02 (fractions of each dimension's range; the
dissertation does not list its values)."""
SCALES = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0)
"""Scales s of the generalisation sweep (docs/studies/hrl.md: 1…7, trained at 4)."""
START_RANGES = tuple(round(0.1 + 0.05 * i, 2) for i in range(9))
"""Start ranges d of the generalisation sweep (docs/studies/hrl.md: 0.1…0.5 in steps of 0.05)."""
FAMILIES = ("noise", "fgsm_manager", "fgsm_worker", "env")
"""Sweep families (module docstring)."""


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """What one sweep evaluates."""

    epsilons: tuple[float, ...] = EPSILONS
    """Attack budgets ε (fractions of each observation dimension's range)."""
    scales: tuple[float, ...] = SCALES
    """Env scales s (evaluated at the env's default start range)."""
    start_ranges: tuple[float, ...] = START_RANGES
    """Env start ranges d (evaluated at the env's default scale)."""
    episodes: int = 100
    """Episodes per point and instance (docs/studies/hrl.md: 100)."""
    families: tuple[str, ...] = FAMILIES
    """Families to run (a subset of `FAMILIES`)."""
    seed: int = 0
    """Seed of episode starts and noise draws."""
    block: int | None = None
    """Points per call of a family's program (None: all at once; smaller blocks lower peak
    memory, show finer progress and stop each block as soon as its episodes end)."""

    def __post_init__(self):
        if self.episodes < 1:
            raise ValueError(f"episodes={self.episodes!r}: expected an integer >= 1")
        bad = [f for f in self.families if f not in FAMILIES]
        if bad:
            raise ValueError(f"families={self.families!r}: {bad} not in {FAMILIES}")
        if any(not 0.0 <= e <= 1.0 for e in self.epsilons):
            raise ValueError(f"epsilons={self.epsilons!r}: expected values in [0, 1]")
        if any(s <= 0 for s in self.scales) or any(d < 0 for d in self.start_ranges):
            raise ValueError(f"scales={self.scales!r} must be > 0 and start_ranges={self.start_ranges!r} >= 0")
        if self.block is not None and self.block < 1:
            raise ValueError(f"block={self.block!r}: expected None or an integer >= 1")


class Family(NamedTuple):
    """One compiled sweep: `run(state, values [k], key) -> EvalResult` per point."""

    name: str
    """One of `FAMILIES`."""
    rows: list[dict]
    """Per point, the row fields that name it (attack, level, type, param, value)."""
    values: np.ndarray
    """float32 [points, k]: the traced values of each point."""
    run: Callable[[Any, jax.Array, jax.Array], EvalResult]
    """One instance at one point: `run(state, values [k], key)`."""


def _is_hierarchy(loaded: LoadedRun) -> bool:
    return loaded.trainer.levels is not None


def _env_params(loaded: LoadedRun, scale: jax.Array | None = None, start_range: jax.Array | None = None):
    base = loaded.env.default_params()
    changes = {k: jnp.asarray(v, jnp.float32) for k, v in (("scale", scale), ("start_range", start_range))
               if v is not None}
    return base.replace(**changes) if changes else None


def _has_env_params(loaded: LoadedRun) -> bool:
    params = loaded.env.default_params()
    return all(hasattr(params, name) for name in ("scale", "start_range"))


def _step_key(key: jax.Array, steps: jax.Array) -> jax.Array:
    return jax.random.fold_in(key, steps)


def families(loaded: LoadedRun, config: SweepConfig) -> list[Family]:
    """The families of `config` that apply to `loaded` (module docstring)."""
    out = [_noise_family(loaded, config)] if "noise" in config.families else []
    out += _fgsm_families(loaded, config)
    if "env" in config.families and _has_env_params(loaded):
        out.append(_env_family(loaded, config))
    return out


def _flat(loaded: LoadedRun, episodes: int) -> Callable:
    """`evaluate(state, key, observe=None, env_params=None)` of a flat agent's greedy policy."""
    def flat(state, key, observe=None, env_params=None):
        return evaluate(loaded.env, loaded.trainer.act, state, key, episodes, env_params, observe)

    return flat


def _noise_family(loaded: LoadedRun, config: SweepConfig) -> Family:
    """Observation noise at every ε: a flat agent's observation, or a hierarchy's views by
    dependency type (`hrljax.attacks.TYPES`)."""
    trainer, n = loaded.trainer, config.episodes
    noise = make_noise(loaded.env.observation_bounds)
    eps = [float(e) for e in config.epsilons]
    if _is_hierarchy(loaded):
        def run(hs, v, key):
            k_obs = jax.random.fold_in(key, 7)

            def observe(hs, obs, goal):
                return dependency_views(noise, None, obs, _step_key(k_obs, hs.steps), v[0], v[1])
            return trainer.evaluate(hs, key, n, None, observe)

        levels = {1: "both", 2: "both", 3: "manager", 4: "worker"}
        grid = [(e, t) for t in TYPES for e in eps]
        rows = [dict(attack="noise", level=levels[t], type=t, param="eps", value=e) for e, t in grid]
    else:
        flat = _flat(loaded, n)

        def run(state, v, key):
            return flat(state, key, lambda p, obs, k: noise(p, obs, k, v[0]))

        grid = [(e,) for e in eps]
        rows = [dict(attack="noise", level="agent", type=None, param="eps", value=e) for e in eps]
    return Family("noise", rows, np.asarray(grid, np.float32), run)


def _fgsm_points(heads: Heads, level: str, eps: list[float]) -> tuple[list[dict], np.ndarray]:
    """(rows, values): targeted at every ε, and non-targeted where `heads` allows it."""
    kinds = (1.0, 0.0) if heads.untargeted else (1.0,)
    grid = [(e, t) for t in kinds for e in eps]
    rows = [dict(attack="fgsm_targeted" if t else "fgsm_untargeted", level=level, type=None, param="eps",
                 value=e) for e, t in grid]
    return rows, np.asarray(grid, np.float32)


def _fgsm_families(loaded: LoadedRun, config: SweepConfig) -> list[Family]:
    """FGSM on a hierarchy's manager and worker, or on a flat agent (as `fgsm_worker`), where
    the level has heads to differentiate."""
    trainer, n = loaded.trainer, config.episodes
    bounds = loaded.env.observation_bounds
    eps = [float(e) for e in config.epsilons]
    out: list[Family] = []
    if not _is_hierarchy(loaded):
        if "fgsm_worker" in config.families and trainer.heads is not None:
            flat = _flat(loaded, n)

            def run(state, v, key):
                return flat(state, key, lambda p, obs, k: fgsm_attack(trainer.heads, p, obs, v[0], bounds, v[1] > 0.5))

            out.append(Family("fgsm_worker", *_fgsm_points(trainer.heads, "agent", eps), run))
        return out
    manager, worker = trainer.levels.manager, trainer.levels.worker
    if "fgsm_manager" in config.families and manager.heads is not None:
        def run(hs, v, key):
            def observe(hs, obs, goal):
                seen = fgsm_attack(manager.heads, hs.manager, obs, v[0], bounds, v[1] > 0.5)
                return seen, seen
            return trainer.evaluate(hs, key, n, None, observe)

        out.append(Family("fgsm_manager", *_fgsm_points(manager.heads, "manager", eps), run))
    if "fgsm_worker" in config.families:
        # params of the worker's heads: (worker state, the goal it holds now)
        heads = worker.heads or Heads(output=lambda p, o: worker.act(p[0], o, p[1]))

        def run_worker(hs, v, key):
            def observe(hs, obs, goal):
                seen = fgsm_attack(heads, (hs.worker, goal), obs, v[0], bounds, v[1] > 0.5)
                return seen, seen
            return trainer.evaluate(hs, key, n, None, observe)

        out.append(Family("fgsm_worker", *_fgsm_points(heads, "worker", eps), run_worker))
    return out


def _env_family(loaded: LoadedRun, config: SweepConfig) -> Family:
    """The env changes: each scale at the default start range, then each start range at the
    default scale."""
    trainer, n, hier, flat = loaded.trainer, config.episodes, _is_hierarchy(loaded), _flat(loaded, config.episodes)
    base = loaded.env.default_params()
    s0, d0 = float(base.scale), float(base.start_range)
    grid = [(float(s), d0) for s in config.scales] + [(s0, float(d)) for d in config.start_ranges]
    rows = ([dict(attack="scale", level=None, type=None, param="scale", value=float(s)) for s in config.scales]
            + [dict(attack="start_range", level=None, type=None, param="start_range", value=float(d))
               for d in config.start_ranges])

    def run(state, v, key):
        params = _env_params(loaded, v[0], v[1])
        if hier:
            return trainer.evaluate(state, key, n, params)
        return flat(state, key, env_params=params)

    return Family("env", rows, np.asarray(grid, np.float32), run)


def compile_family(family: Family):
    """`program(states [I, ...], values [P, k], key) -> EvalResult` leaves [I, P, episodes]."""
    per_point = jax.vmap(family.run, in_axes=(None, 0, None))
    return jax.jit(jax.vmap(per_point, in_axes=(0, None, None)))


def run_family(family: Family, state: Any, key: jax.Array, block: int | None = None,
               program=None, progress: Callable[[int], None] | None = None) -> EvalResult:
    """Evaluates every point of `family` for every instance of `state`; numpy leaves
    [I, P, episodes]. With `block`, points go `block` at a time through the same program
    (the last block is padded with its final point, and the padding dropped)."""
    program = program or compile_family(family)
    values = family.values
    size = len(values) if block is None else min(block, len(values))
    parts = []
    for start in range(0, len(values), size):
        chunk = values[start:start + size]
        pad = size - len(chunk)
        if pad:
            chunk = np.concatenate([chunk, np.repeat(chunk[-1:], pad, axis=0)])
        res = jax.tree.map(np.asarray, program(state, jnp.asarray(chunk), key))
        parts.append(jax.tree.map(lambda x: x[:, :size - pad], res))
        if progress is not None:
            progress(size - pad)
    return jax.tree.map(lambda *xs: np.concatenate(xs, axis=1), *parts)


def sweep(loaded: LoadedRun, config: SweepConfig, name: str | None = None,
          progress: Callable[[int], None] | None = None) -> list[dict]:
    """Tidy rows (module docstring) of every family of `config` for every instance of `loaded`."""
    state = without_buffers(loaded.state, batch_dims=1)
    key = jax.random.PRNGKey(config.seed)
    rows = []
    for family in families(loaded, config):
        res = run_family(family, state, key, config.block, progress=progress)
        for i in range(res.returns.shape[0]):
            for p, point in enumerate(family.rows):
                rows.append({"env": loaded.env_name, "agent": name or loaded.algo, "instance": i, **point,
                             "mean_return": float(res.returns[i, p].mean()),
                             "success_rate": float(res.success[i, p].mean()),
                             "episodes": int(res.returns.shape[2])})
    return rows


def count_points(loaded: LoadedRun, config: SweepConfig) -> int:
    """Points of `loaded`'s sweep (for a progress bar)."""
    return sum(len(f.rows) for f in families(loaded, config))


def main(argv: list[str] | None = None) -> int:
    """CLI entry (module docstring); returns the exit code (2 on a bad value)."""
    p = argparse.ArgumentParser(prog="python -m hrljax.eval.sweep", description=__doc__.splitlines()[0])
    p.add_argument("--env", required=True, choices=hrljax.registered(), metavar="ENV",
                   help="the env whose trained runs to sweep: " + ", ".join(hrljax.registered()))
    p.add_argument("--agents", nargs="*", default=None, metavar="ALGO",
                   help="algorithms to evaluate (default: every one found under --runs-dir)")
    p.add_argument("--runs-dir", default="runs", help="root of the run directories (default: runs)")
    p.add_argument("--episodes", type=int, default=SweepConfig.episodes, help=f"episodes per point and instance (default: {SweepConfig.episodes})")
    p.add_argument("--families", nargs="*", default=list(FAMILIES), choices=FAMILIES, metavar="FAMILY",
                   help="sweep families (default: all): " + ", ".join(FAMILIES))
    p.add_argument("--block", type=int, default=None, help="points per compiled call (default: all at once)")
    p.add_argument("--seed", type=int, default=0, help="seed of the evaluation episodes (default: 0)")
    p.add_argument("--out", default=None, help="JSON path (default: <runs-dir>/<env>/sweep/sweep.json)")
    p.add_argument("--devices", type=int, default=None,
                   help="XLA host devices to split episodes over (default: one per core; 0: leave JAX as it is)")
    args = p.parse_args(argv)
    if args.devices != 0:
        use_host_devices(args.devices)
    try:
        config = SweepConfig(episodes=args.episodes, families=tuple(args.families), seed=args.seed, block=args.block)
        run_dirs = find_runs(args.runs_dir, args.env, args.agents)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if not run_dirs:
        print(f"error: no trained runs under {pathlib.Path(args.runs_dir) / args.env}", file=sys.stderr)
        return 2
    enable_compilation_cache()
    out = pathlib.Path(args.out or pathlib.Path(args.runs_dir) / args.env / "sweep" / "sweep.json")
    t0 = time.perf_counter()
    loaded = [load_run(d) for d in run_dirs]
    total = sum(count_points(run, config) for run in loaded)
    rows = []
    with tqdm(total=total, unit="point", desc=f"sweep {args.env}") as bar:
        for run in loaded:
            bar.set_postfix(agent=run.algo, instances=run.instances)
            rows += sweep(run, config, progress=bar.update)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"config": dataclasses.asdict(config), "runs": [str(d) for d in run_dirs],
                               "wall_s": time.perf_counter() - t0, "rows": rows}, indent=1) + "\n")
    paths = plot_sweep(rows, out.parent)
    print(f"wrote {out} ({len(rows)} rows) and {len(paths)} figures in {out.parent}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
