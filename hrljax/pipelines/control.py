"""`make reproduce STUDY=control`: the control study, DDPG against PID on the second-order plant.

Source: "Application of deep reinforcement learning for control problems", NTNU 2019 (§4;
docs/studies/control.md). Every controller is run on the same random `setpoint_change`
scenarios (second-order plant, setpoint 0 → ±U(2, 10) at a random time in [1, 10] s, 20 s
episodes): for seed i, `episodes` scenarios drawn from one key, the same for every controller.

Controllers (the rows of the table):

* **PID hand** — the study's hand-tuned gains (6.4, 0.4, 3.8);
* **PID ZN** — Ziegler–Nichols from the ultimate gain and period found on the sampled plant;
* **PID gradient** — `jax.grad` of IAE + 0.01·TV(u) through the closed loop, from ZN
  (`hrljax.control.gradient`), one descent per seed on its own random scenarios;
* **DDPG direct** (E3) — DDPG acting on `u` in `setpoint_change`, reward −|e|;
* **DDPG Δu reward** (E4) — the same with the reward −e² − 0.01·Δu² (eq. 4.1), 1.5× the budget
  (the study's 30 epochs against 20);
* **PID RL one-step** (E5) — DDPG on `pid_tuning`; its gains are the actor's output at the
  (constant) first observation, then run as a PID;
* **PID RL online** — DDPG on `online_tuning` (ΔK every step, from gains 0);
* **DDPG output adjustment** (E5) — DDPG on `output_adjustment` (added to the hand PID).

Extra stages (`--experiments e1 e2`, the default), each a DDPG direct-control row on the same scenarios,
against the **DDPG direct** row (hidden (128, 64), polyak 0.995 i.e. `tau` 0.005, learning rates
10⁻³) as their reference:

* **E1 hidden (400, 300)**, **E1 hidden (64, 32)** — the network sizes (actor and critic);
* **E2 polyak 0.99, lr 10⁻²** — `tau` 0.01 (the target takes 1 − polyak of the online weights per
  update) with actor and critic learning rates 10⁻².

Each DDPG row trains `seeds` seeds as one vmapped program with running-normalised observations
and a replay buffer the size of the run (see `ddpg_config`). Metrics per scenario
(`hrljax.eval.control_metrics`, the event at the setpoint step), averaged over the scenarios
of a seed; the table gives the mean over seeds with its 95 % bootstrap CI
(`hrljax.eval.stats.interval`). Writes `<out>/result.json`, `result.md`,
`responses.png` (step responses and u(t) of every controller in one scenario) and
`training.png` (training return, mean ± std over seeds) and, with the extra stages,
`experiments.png` (their training returns against the reference's).
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import time
import typing
from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np
import tyro

import hrljax
from hrljax.agents.ddpg import DDPGConfig
from hrljax.agents.registry import agent
from hrljax.control.gradient import GradientTuningConfig, tune
from hrljax.control.ziegler_nichols import ultimate_gain, zn_gains
from hrljax.envs.control import HAND_GAINS, pid_config, pid_rollout
from hrljax.eval.control_metrics import METRICS, response_metrics
from hrljax.io.cache import enable_compilation_cache
from hrljax.pipelines import control_report as report
from hrljax.pipelines import stages as stages_lib
from hrljax.pipelines.stages import Stage
from hrljax.pipelines.tasks import log_line

SCENARIO = "setpoint_change"

EXPERIMENTS = {
    "e1": (("E1 hidden (400, 300)", {"actor_hidden": (400, 300), "critic_hidden": (400, 300)}),
           ("E1 hidden (64, 32)", {"actor_hidden": (64, 32), "critic_hidden": (64, 32)})),
    "e2": (("E2 polyak 0.99, lr 10⁻²", {"tau": 0.01, "actor_lr": 1e-2, "critic_lr": 1e-2}),),
}
"""The extra stages: `{name: ((row, DDPGConfig overrides), ...)}`; the reference of each is the
DDPG direct row."""


@dataclasses.dataclass(frozen=True)
class PipelineConfig:
    """Budgets and places of the control pipeline."""

    out: str = "runs/studies/control"
    """Where `result.json`, `result.md` and the figures go (`make reproduce STUDY=control`
    gives `benchmarks/control`, the canonical record)."""
    seeds: int = 5
    """Seeds of every DDPG row and of the gradient tuning; scenario sets of every row."""
    episodes: int = 100
    """Random scenarios per seed."""
    ddpg_steps: int = 60_000
    """Env steps per seed of the direct-control DDPG rows (the study: 20 epochs × 5000 = 10⁵)."""
    tuning_steps: int = 6_000
    """Env steps per seed of one-step PID tuning (each step runs a whole 200-step scenario)."""
    num_envs: int = 8
    """Parallel envs per DDPG seed."""
    hidden: tuple[int, ...] = (128, 64)
    """Actor and critic hidden widths (the study's choice for most of its tests)."""
    grad_iterations: int = 300
    """Adam steps of the gradient tuning."""
    grad_batch: int = 16
    """Random scenarios per gradient step."""
    figures: bool = True
    """Write the figures."""
    experiments: tuple[Literal["e1", "e2"], ...] = ("e1", "e2")
    """Extra stages: `e1` (hidden sizes (400, 300) and (64, 32)), `e2` (polyak 0.99 with
    learning rates 10⁻²); each row costs about one DDPG direct row, (400, 300) several. They need
    the reference's `hidden` (128, 64)."""

    def __post_init__(self):
        for field in ("seeds", "episodes", "ddpg_steps", "tuning_steps", "num_envs", "grad_iterations", "grad_batch"):
            if not getattr(self, field) >= 1:
                raise ValueError(f"PipelineConfig.{field} must be >= 1, got {getattr(self, field)!r}")
        for name in self.experiments:
            if name not in EXPERIMENTS:
                raise ValueError(f"PipelineConfig.experiments: {name!r} is not one of {sorted(EXPERIMENTS)}")
        if self.experiments and tuple(self.hidden) != (128, 64):
            raise ValueError(f"PipelineConfig.hidden must be (128, 64) with experiments (their reference), "
                             f"got {tuple(self.hidden)!r}")


def ddpg_config(cfg: PipelineConfig, steps: int, **overrides) -> DDPGConfig:
    """Spinning Up's DDPG (batch 100, γ 0.99, polyak 0.995, lr 10⁻³, noise 0.1) at a small budget:
    `steps` env steps, a replay buffer of the whole run, `min(2000, steps/5)` random steps first,
    running-normalised observations, `cfg.hidden` networks, 20 chunks (the training curve);
    `overrides` replace DDPGConfig fields (the extra stages); every row's agent config is built
    here."""
    chunk = max(cfg.num_envs, (steps // 20) // cfg.num_envs * cfg.num_envs)
    base = dict(num_envs=cfg.num_envs, total_steps=chunk * 20, chunk_steps=chunk,
                learning_starts=min(2000, steps // 5), batch_size=100, buffer_size=chunk * 20,
                actor_hidden=tuple(cfg.hidden), critic_hidden=tuple(cfg.hidden), normalise_obs=True)
    return DDPGConfig(**(base | overrides))


def _start(state) -> jax.Array:
    """int32 [] trace index of the setpoint step (traces start after the first env step)."""
    data = state.data.inner.data if hasattr(state.data, "inner") else state.data
    return jnp.maximum(data.sp_step - 1, 0)


def policy_traces(env, act, keys: jax.Array) -> dict:
    """`y`, `u`, `setpoint` float32 [N, T] and `start` int32 [N] of `act(obs) -> action`
    run in `env` from the scenarios of `keys` [N]."""

    def one(key):
        s0 = env.reset(key)

        def body(s, _):
            s = env.step(s, act(s.obs))
            return s, {k: s.metrics[k] for k in ("y", "u", "setpoint")}

        return {**jax.lax.scan(body, s0, None, length=env.episode_length)[1], "start": _start(s0)}

    return jax.vmap(one)(keys)


def pid_traces(env, gains: jax.Array, keys: jax.Array) -> dict:
    """As `policy_traces` for the PID with `gains` float32 [3] on `env` (a ControlEnv)."""
    def one(key):
        s0 = env.reset(key)
        traces = pid_rollout(env, pid_config(env.config), s0, gains)[1]
        return {k: traces[k] for k in ("y", "u", "setpoint")} | {"start": _start(s0)}

    return jax.vmap(one)(keys)


def scenario_keys(seed: int, episodes: int) -> jax.Array:
    """The scenarios of seed `seed` (shared by every controller)."""
    return jax.random.split(jax.random.fold_in(jax.random.PRNGKey(2019), seed), episodes)


def summarise(traces: dict, dt: float) -> dict:
    """Per-seed metrics of traces with leading axes [seeds, N]: `{metric: [seeds]}` (mean over
    the scenarios where defined) plus `settled` (fraction of scenarios inside the 2 % band at
    the end)."""
    m = {k: np.asarray(v, np.float64) for k, v in
         response_metrics(traces["y"], traces["u"], traces["setpoint"], dt, traces["start"]).items()}
    out = {k: [float(x) for x in np.nanmean(m[k], axis=1)] for k in METRICS}
    out["settled"] = [float(x) for x in np.mean(np.isfinite(m["settling_time"]), axis=1)]
    return out


def pid_rows(cfg: PipelineConfig, keys: jax.Array, log=print) -> tuple[dict, dict, dict]:
    """Traces [seeds, N, T], gains and notes of the PID rows: hand, ZN, gradient."""
    env = hrljax.make(SCENARIO)
    ult = ultimate_gain(env.plant(env.default_params()), env.dt)
    zn = jnp.clip(jnp.asarray(zn_gains(ult), jnp.float32), 0.0, 10.0)
    grad_cfg = GradientTuningConfig(iterations=cfg.grad_iterations, batch=cfg.grad_batch)
    t0 = time.perf_counter()
    tuned, history = jax.jit(jax.vmap(lambda k: tune(env, zn, k, grad_cfg)))(
        jax.random.split(jax.random.PRNGKey(7), cfg.seeds))
    grad_wall = time.perf_counter() - t0
    log(f"[control] ZN: K_u {ult.gain:.3f}, T_u {ult.period:.3f} s; gradient tuning {grad_wall:.0f} s")
    per_seed = jax.jit(jax.vmap(lambda g, k: pid_traces(env, g, k)))
    hand = jnp.asarray(HAND_GAINS, jnp.float32)
    traces = {"PID hand": per_seed(jnp.broadcast_to(hand, (cfg.seeds, 3)), keys),
              "PID ZN": per_seed(jnp.broadcast_to(zn, (cfg.seeds, 3)), keys),
              "PID gradient": per_seed(tuned, keys)}
    gains = {"PID hand": np.tile(np.asarray(hand), (cfg.seeds, 1)), "PID ZN": np.tile(np.asarray(zn), (cfg.seeds, 1)),
             "PID gradient": np.asarray(tuned)}
    notes = {"ultimate_gain": ult.gain, "ultimate_period_s": ult.period, "gradient_wall_s": grad_wall,
             "gradient_loss_first_last": [[float(h[0]), float(h[-1])] for h in np.asarray(history)],
             "gradient_config": dataclasses.asdict(grad_cfg)}
    return env, traces, {k: v.tolist() for k, v in gains.items()}, notes


@dataclasses.dataclass(frozen=True)
class DDPGRow:
    """One DDPG row of the table: its training `stage` (trained in this process, every seed in
    one program; nothing is written under `runs/`), the index `key` its seeds' keys come from
    (each row its own), and the `DDPGConfig` fields it changes from `ddpg_config` (the extra
    stages)."""

    key: int
    """Seeds' keys: `split(fold_in(PRNGKey(100), key), seeds)`."""
    stage: Stage
    """What it trains: `algo` ddpg on `env` with `env_overrides`."""
    agent_overrides: dict = dataclasses.field(default_factory=dict)
    """`DDPGConfig` fields replaced in `stage.agent`."""


class Trained(typing.NamedTuple):
    """A trained DDPG row (`train_ddpg`)."""

    env: typing.Any
    """The bare env it trained on."""
    trainer: typing.Any
    """Its `Trainer` (`act` is the greedy policy)."""
    states: typing.Any
    """Training states, leaves [seeds, ...]."""
    curve: np.ndarray
    """float64 [seeds, chunks]: the training episode return per chunk."""
    wall_s: float
    """Training wall-clock [s], compilation included."""


def _row(cfg: PipelineConfig, key: int, label: str, env: str, steps: int, env_overrides: dict | None = None,
         **agent_overrides) -> DDPGRow:
    """A `DDPGRow` of `steps` env steps per seed (`ddpg_config`)."""
    stage = Stage(label, env, "ddpg", ddpg_config(cfg, steps, **agent_overrides), seeds=cfg.seeds,
                  env_overrides=env_overrides or {})
    return DDPGRow(key, stage, agent_overrides)


def ddpg_rows(cfg: PipelineConfig) -> list[DDPGRow]:
    """The DDPG rows: direct control, the Δu reward, one-step and online PID tuning, output
    adjustment (keys 0–4), then the extra stages `cfg.experiments` (DDPG direct control on
    `SCENARIO` at `cfg.ddpg_steps`; keys from 5 on, fixed by each row's place in `EXPERIMENTS`)."""
    rows = [_row(cfg, 0, "DDPG direct", SCENARIO, cfg.ddpg_steps),
            _row(cfg, 1, "DDPG Δu reward", SCENARIO, cfg.ddpg_steps * 3 // 2, {"reward": "squared_du"}),
            _row(cfg, 2, "PID RL one-step", "pid_tuning", cfg.tuning_steps),
            _row(cfg, 3, "PID RL online", "online_tuning", cfg.ddpg_steps),
            _row(cfg, 4, "DDPG output adjustment", "output_adjustment", cfg.ddpg_steps)]
    every = [r for rows in EXPERIMENTS.values() for r in rows]
    rows += [_row(cfg, 5 + every.index(r), r[0], SCENARIO, cfg.ddpg_steps, **r[1])
             for name in cfg.experiments for r in EXPERIMENTS[name]]
    return rows


def train_ddpg(row: DDPGRow, log=print) -> Trained:
    """Trains `row`'s stage, every seed in one vmapped program."""
    stage = row.stage
    env = hrljax.make(stage.env, **stage.env_overrides)
    trainer = agent(stage.algo)[1](stage.agent, env)
    t0 = time.perf_counter()
    keys = jax.random.split(jax.random.fold_in(jax.random.PRNGKey(100), row.key), stage.seeds)
    states, metrics = jax.block_until_ready(jax.jit(jax.vmap(trainer.train))(keys))
    wall = time.perf_counter() - t0
    log(f"[control] DDPG on {stage.env}{' ' + str(stage.env_overrides) if stage.env_overrides else ''}"
        f"{' ' + str(row.agent_overrides) if row.agent_overrides else ''}: "
        f"{stage.seeds} seeds × {stage.agent.total_steps:,} steps in {wall:.0f} s")
    return Trained(env, trainer, states, np.asarray(metrics["episode_return"], np.float64), wall)


def _record(row: DDPGRow, trained: Trained) -> dict:
    """The training record of one DDPG row (`result.json["training"][row]`)."""
    config = row.stage.agent
    return {"env": row.stage.env, "env_overrides": row.stage.env_overrides,
            "agent_overrides": {k: list(v) if isinstance(v, tuple) else v for k, v in row.agent_overrides.items()},
            "total_steps": config.total_steps, "chunk_steps": config.chunk_steps, "wall_s": trained.wall_s,
            "episode_return": [[None if not np.isfinite(v) else float(v) for v in seed] for seed in trained.curve]}


def rl_rows(cfg: PipelineConfig, keys: jax.Array, log=print) -> tuple[dict, dict, dict]:
    """Traces, learned gains and training records of the DDPG rows (`ddpg_rows`). A one-step
    tuning row's gains are its actor's output at the first observation, run as a PID on
    `SCENARIO`."""
    direct = hrljax.make(SCENARIO)
    traces, gains, training = {}, {}, {}
    for row in ddpg_rows(cfg):
        label = row.stage.name
        trained = train_ddpg(row, log)
        trainer = trained.trainer
        if row.stage.env == "pid_tuning":
            g = jax.vmap(lambda s: trainer.act(s, jnp.zeros(1, jnp.float32)))(trained.states)
            gains[label] = np.asarray(g).tolist()
            traces[label] = jax.jit(jax.vmap(lambda gg, k: pid_traces(direct, gg, k)))(g, keys)
        else:
            env = trained.env
            traces[label] = jax.jit(jax.vmap(lambda s, k: policy_traces(env, lambda o: trainer.act(s, o), k)))(
                trained.states, keys)
        training[label] = _record(row, trained)
    return traces, gains, training


def run(cfg: PipelineConfig, log=print) -> tuple[dict, dict]:
    """Every row: `(result without provenance, traces)`."""
    env = hrljax.make(SCENARIO)
    keys = jnp.stack([scenario_keys(i, cfg.episodes) for i in range(cfg.seeds)])
    _, traces, gains, notes = pid_rows(cfg, keys, log)
    rl_traces, rl_gains, training = rl_rows(cfg, keys, log)
    traces.update(rl_traces)
    gains.update(rl_gains)
    rows = {label: summarise(tr, env.dt) for label, tr in traces.items()}
    for label, t in training.items():  # the training return of the last chunk, per seed
        rows[label]["final_return"] = [None if v is None else float(v) for v in (s[-1] for s in t["episode_return"])]
    meta = {"seeds": cfg.seeds, "episodes": cfg.episodes, "scenario": SCENARIO,
            "env": dataclasses.asdict(env.config), "dt": env.dt, "episode_length": env.episode_length,
            "config": dataclasses.asdict(cfg), "ddpg": dataclasses.asdict(ddpg_config(cfg, cfg.ddpg_steps)),
            "experiments": list(cfg.experiments), **notes}
    return {"meta": meta, "gains": gains, "training": training, "per_seed": rows}, traces


def parse(argv=None) -> PipelineConfig:
    """The pipeline's settings from the command line (`argv`; default `sys.argv[1:]`)."""
    return tyro.cli(PipelineConfig, args=argv, description=__doc__.splitlines()[0])


def main(argv=None) -> int:
    cfg = parse(argv)
    enable_compilation_cache()
    made = stages_lib.provenance("hrljax.pipelines.control", argv)
    t0 = time.perf_counter()
    res, traces = run(cfg, log=log_line)
    out = pathlib.Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    res = {"provenance": made, **res}
    res["intervals"] = report.intervals(res["per_seed"])
    res["claims"] = report.check_claims(res["intervals"])
    if cfg.figures:
        main_rows = {k: v for k, v in traces.items() if not k.startswith(("E1 ", "E2 "))}
        main_training = {k: v for k, v in res["training"].items() if k in main_rows}
        res["meta"]["figures"] = [report.plot_responses(main_rows, res["meta"]["dt"], out / "responses.png").name,
                                  report.plot_training(main_training, out / "training.png").name]
        if cfg.experiments:
            res["meta"]["figures"].append(report.plot_experiments(res["training"], out / "experiments.png").name)
    res["meta"]["wall_s"] = time.perf_counter() - t0
    (out / "result.json").write_text(json.dumps(res, indent=1) + "\n")
    (out / "result.md").write_text(report.markdown(res))
    print(report.markdown(res))
    print(f"wrote {out / 'result.json'}, {out / 'result.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
