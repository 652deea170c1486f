"""HIRO (Nachum et al. 2018) and the dissertation's manager variants, trained end to end under `jit`.

A goal-setting hierarchy on `hrljax.agents.hrl.rollout`: a TD3 worker follows relative
goals on the env's declared goal dimensions (`Env.hierarchy`), rewarded
`−‖s + g − s'‖` (`.goals`), and a manager (`.hiro_managers`) sets a goal every `c` steps.
The type of `HIROConfig.manager` is the kind of manager (docs/studies/hrl.md):

| algorithm | `manager` | what sets the goals |
| --- | --- | --- |
| `hiro` | `TD3ManagerConfig` | HIRO's TD3 manager on the env reward, with off-policy goal relabelling |
| `hiro_dqn` | `DQNManagerConfig` | a double DQN over the 11 × 11 vertices of a grid on the goal space |
| `hiro_random` | `RandomManagerConfig` | uniform goals in the goal space (deterministic, nothing learned) |
| `hiro_pheromone` | `PheromoneManagerConfig` | the weighted successor states of the 5 best episodes (`.pheromone`) |
| `hiro_blend` | `PheromoneManagerConfig` with `blend_decay_steps` | pheromone mixed with uniform goals, the uniform share decaying 1 → 0 |

`freeze_worker_at` (`hiro_frozen`) stops the worker's updates for good once its
100-episode average env return exceeds the threshold; a manager `learning_starts` later than the
worker's keeps the manager frozen while the worker learns first. Both replay buffers live on the
device; the whole state (both levels, buffers, env, keys) is one pytree, checkpointed as a unit.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from hrljax.agents.common.acting import to_env_action
from hrljax.agents.common.checks import check_fields
from hrljax.agents.common.noise import gaussian_noise
from hrljax.agents.common.replay import ReplayBuffer, Transition, replay_add, replay_init, replay_sample
from hrljax.agents.common.trainer import Trainer
from hrljax.agents.ddpg.learner import LearnerState, attack_heads, make_learner
from hrljax.agents.hrl.goals import goal_transition, intrinsic_reward
from hrljax.agents.hrl.hiro_managers import (
    MANAGERS,
    DQNManagerConfig,
    PheromoneManagerConfig,
    RandomManagerConfig,
    TD3ManagerConfig,
    grid_goals,
    make_manager,
    make_random_manager,
    manager_kind,
)
from hrljax.agents.hrl.levels import check_td3_level, exploration_std, net_input, repeat, view
from hrljax.agents.hrl.rollout import Worker, WorkerStep, make_trainer
from hrljax.agents.td3 import TD3LearnerConfig
from hrljax.envs.base import Env, Hierarchy
from hrljax.validation import validate

__all__ = ["MANAGERS", "DQNManagerConfig", "HIROBlendConfig", "HIROConfig", "HIRODQNConfig", "HIROFrozenConfig",
           "HIROPheromoneConfig", "HIRORandomConfig", "HIROWorkerState", "PheromoneManagerConfig",
           "RandomManagerConfig", "TD3ManagerConfig", "grid_goals", "make_hiro_worker", "make_manager",
           "make_random_manager", "make_train", "manager_kind"]

HIRO_LEVEL = dict(batch_size=64, buffer_size=100_000, actor_hidden=(128, 128), critic_hidden=(128, 128),
                  updates_per_step=4)
"""What HIRO's two TD3 levels change from `TD3LearnerConfig`'s defaults."""


@dataclasses.dataclass(frozen=True)
class HIROConfig:
    """HIRO hyperparameters: the hierarchy's own fields, and one config per level.

    A level holds its agent's learner config (`TD3LearnerConfig`, the manager's kind's config),
    not the agent's whole config: a level has no run of its own, the hierarchy owns
    `num_envs`, `total_steps` and `chunk_steps`, so no level flag exists only to be ignored. The
    manager's kind is its config's type, fixed by the algorithm (`hiro`: `TD3ManagerConfig`,
    `hiro_dqn`: `DQNManagerConfig`, …; module docstring), so `--manager.*` lists only what
    that manager reads. On the command line: `--worker.batch-size 64 --manager.actor-lr 3e-4`.

    Defaults: the dissertation's Point settings (the HRL adversarial study, docs/studies/hrl.md:
    2×128 hidden, actor Adam 1e-4, batch 64, buffers 100k, γ 0.99, τ 0.005, target noise 0.2
    clipped 0.5, policy delay 2, c = 10, raw manager reward) where it gives them; HIRO's original
    code for the rest (critic Adam 1e-3, twin critics, Gaussian exploration σ 0.1 for Point, 10
    relabelling candidates). Both levels start from the same learner settings."""

    num_envs: int = 16
    """Environments stepped in parallel."""
    total_steps: int = 1_000_000
    """Env steps to train for, summed over the parallel envs."""
    chunk_steps: int = 8_000
    """Env steps per compiled chunk; a multiple of `num_envs * segment_steps`."""
    segment_steps: int = 10
    """c: env steps per manager decision (HIRO and the dissertation: 10)."""
    freeze_worker_at: float | None = None
    """Freeze the worker once its 100-episode average env return exceeds this (docs/studies/hrl.md: 70)."""
    scale_inputs: bool = False
    """Feed every network (both levels) its view of the observation mapped affinely from the
    env's declared observation box to [−1, 1] (`Env.observation_bounds`); goals stay in metres.
    Off (the dissertation and HIRO feed raw observations), the Point envs' time input t/10
    spans [0, 50] while the positions span a few metres. Measured on PointPush (5 seeds, 600k
    steps, experiments/README.md): no seed solved; the best peaked at 59."""
    worker: TD3LearnerConfig = TD3LearnerConfig(**HIRO_LEVEL)
    """The goal-following TD3 worker: its `learning_starts` ends the uniform random actions (the
    dissertation warms up for 100–200 episodes; 10k steps is 20 PointMaze episodes), and
    `updates_per_step` counts updates per vectorised env step (`num_envs` = 16 transitions).
    HIRO's code makes one update per transition at each level; 4 per 16 (as
    `experiments/point_maze_td3.py`) is a quarter of that at a quarter of the cost. Measured
    on PointMaze, one seed: with 1 per 16 no seed solved in 1M steps; with 4 per 16 the average
    passes 90 by 400k. `critic_lr` (HIRO's code: 1e-3; the dissertation: 1e-4), measured on
    PointMaze, 5 seeds (`benchmarks/hrl_point/result.json`): with 1e-3 all five pass 90 at 248k
    steps; with 1e-4 one of five by 600k. `buffer_size`, measured on PointPush with the noise
    decay of 300k steps (5 seeds, 600k steps, experiments/README.md): 1M did worse than 100k, best
    peak 59 against 92; so did 20k (best peak 42)."""
    manager: TD3ManagerConfig = TD3ManagerConfig(**HIRO_LEVEL)
    """What sets the goals (its type is the kind; module docstring). The TD3 manager's
    `buffer_size` counts its transitions, one per `segment_steps` env steps: at 100k it keeps 10×
    more env steps of history than the worker (1M against 100k at c = 10), every goal since the
    start; at 10k (as much history as the worker's) PointPush did no better: best peak 67 against
    92 (experiments/README.md)."""

    def __post_init__(self):
        validate(self)  # types, finiteness and each field's range (hrljax.validation)
        check_fields(self, positive=["num_envs", "total_steps", "chunk_steps", "segment_steps"])
        per_chunk = self.num_envs * self.segment_steps
        if self.chunk_steps % per_chunk:
            raise ValueError(f"chunk_steps ({self.chunk_steps}) must be a multiple of num_envs * segment_steps "
                             f"({per_chunk})")
        check_td3_level(type(self).__name__, "worker", self.worker)
        if isinstance(self.manager, TD3ManagerConfig):
            check_td3_level(type(self).__name__, "manager", self.manager)

    @property
    def manager_kind(self) -> str:
        """`"td3"`, `"dqn"`, `"random"`, `"pheromone"` or `"blend"` (`manager_kind`)."""
        return manager_kind(self.manager)


@dataclasses.dataclass(frozen=True)
class HIRODQNConfig(HIROConfig):
    """`hiro_dqn`: the DQN manager over 121 grid-vertex goals (the HRL adversarial study §3.6)."""

    manager: DQNManagerConfig = DQNManagerConfig()
    """The DQN manager (see `HIROConfig`)."""


@dataclasses.dataclass(frozen=True)
class HIROFrozenConfig(HIROConfig):
    """`hiro_frozen`: HIRO whose worker freezes at a 100-episode average above 70 (docs/studies/hrl.md)."""

    freeze_worker_at: float | None = 70.0
    """Freeze the worker once its 100-episode average env return exceeds this."""


@dataclasses.dataclass(frozen=True)
class HIRORandomConfig(HIROConfig):
    """`hiro_random`: a uniform random goal every c steps (docs/studies/hrl.md)."""

    manager: RandomManagerConfig = RandomManagerConfig()
    """Uniform goals (see `HIROConfig`)."""


@dataclasses.dataclass(frozen=True)
class HIROPheromoneConfig(HIROConfig):
    """`hiro_pheromone`: the pheromone manager (docs/studies/hrl.md)."""

    manager: PheromoneManagerConfig = PheromoneManagerConfig()
    """The pheromone manager (see `HIROConfig`)."""


@dataclasses.dataclass(frozen=True)
class HIROBlendConfig(HIROConfig):
    """`hiro_blend`: pheromone blended with uniform goals, ε decaying (the HRL adversarial study eq. 5.1)."""

    manager: PheromoneManagerConfig = PheromoneManagerConfig(blend_decay_steps=200_000)
    """The pheromone manager with its uniform share decaying over `blend_decay_steps` (see `HIROConfig`)."""


# -- the worker ------------------------------------------------------------------------------------


@struct.dataclass
class HIROWorkerState:
    """The worker level: its TD3 learner, replay, and the frozen-worker bookkeeping."""

    learner: LearnerState
    """Actor–critic of the worker (input: worker view of the obs ⊕ goal)."""
    buffer: ReplayBuffer
    """Worker transitions with intrinsic rewards."""
    episode_return: jax.Array
    """float32 [num_envs] — env return of the episode in progress."""
    recent: jax.Array
    """float32 [100] — env returns of the last 100 finished episodes (a ring)."""
    recent_count: jax.Array
    """int32 [] — finished episodes written into `recent` so far."""
    frozen: jax.Array
    """float32 [] — 1 once the worker is frozen (it then never updates again)."""


def _track(ws: HIROWorkerState, step: WorkerStep, freeze_at: float | None) -> HIROWorkerState:
    """The 100-episode ring of env returns and the freeze decision (`HIROConfig.freeze_worker_at`)."""
    ret = ws.episode_return + step.reward
    ended = step.done > 0
    slot = (ws.recent_count + jnp.cumsum(ended) - 1) % 100
    recent = ws.recent.at[jnp.where(ended, slot, 100)].set(ret, mode="drop")
    count = ws.recent_count + jnp.sum(ended).astype(jnp.int32)
    frozen = ws.frozen
    if freeze_at is not None:
        full = count >= 100
        frozen = jnp.maximum(frozen, (full & (jnp.mean(recent) > freeze_at)).astype(jnp.float32))
    return ws.replace(episode_return=jnp.where(ended, 0.0, ret), recent=recent, recent_count=count, frozen=frozen)


def make_hiro_worker(config: HIROConfig, env: Env, hier: Hierarchy) -> Worker:
    """HIRO's goal-following TD3 worker (`config.worker`, a `TD3LearnerConfig`)."""
    wc = config.worker
    obs_dim = view(jnp.zeros(env.observation_size), hier.worker_obs).shape[-1]
    act_dim = env.action_size
    learner = make_learner(wc, obs_dim + hier.goal_size, act_dim)
    dims = hier.goal_dims
    B = config.num_envs
    seen = net_input(env, hier.worker_obs, config.scale_inputs)

    def inputs(obs, goal):
        return jnp.concatenate([seen(obs), goal], axis=-1)

    def init(key):
        one = Transition(obs=jnp.zeros(obs_dim + hier.goal_size), action=jnp.zeros(act_dim), reward=jnp.zeros(()),
                         terminal=jnp.zeros(()), next_obs=jnp.zeros(obs_dim + hier.goal_size))
        return HIROWorkerState(learner=learner.init(key), buffer=replay_init(one, wc.buffer_size),
                               episode_return=jnp.zeros(B), recent=jnp.zeros(100),
                               recent_count=jnp.zeros((), jnp.int32), frozen=jnp.zeros(()))

    def act(ws, obs, goal):
        return learner.act(ws.learner, inputs(obs, goal))

    def explore(ws, obs, goal, key, steps):
        k_rand, k_noise = jax.random.split(key)
        greedy = act(ws, obs, goal)
        sigma = exploration_std(wc, steps, config.total_steps)
        noisy = jnp.clip(greedy + gaussian_noise(k_noise, greedy.shape, sigma), -1.0, 1.0)
        uniform = jax.random.uniform(k_rand, greedy.shape, minval=-1.0, maxval=1.0)
        return jnp.where(steps < wc.learning_starts, uniform, noisy)

    def learn(ws, step: WorkerStep, key, steps):
        tr = Transition(obs=inputs(step.obs, step.goal), action=step.action,
                        reward=intrinsic_reward(step.obs, step.goal, step.next_obs, dims),
                        terminal=step.terminal, next_obs=inputs(step.next_obs, step.next_goal))
        ws = _track(ws.replace(buffer=replay_add(ws.buffer, tr)), step, config.freeze_worker_at)

        def update(ws, k):
            k_batch, k_target = jax.random.split(k)
            ls, logs = learner.update(ws.learner, replay_sample(ws.buffer, k_batch, wc.batch_size), k_target)
            return ws.replace(learner=ls), logs

        nan = jnp.float32(jnp.nan)
        skip = {"critic_loss": nan, "actor_loss": nan, "q": nan}
        ws, logs = jax.lax.cond((steps >= wc.learning_starts) & (ws.frozen == 0),
                                lambda ws: repeat(update, ws, key, wc.updates_per_step),
                                lambda ws: (ws, skip), ws)
        return ws, {f"worker_{k}": v for k, v in logs.items()} | {
            "worker_intrinsic_reward": jnp.mean(tr.reward), "worker_frozen": ws.frozen}

    return Worker(init=init, explore=explore, act=act, learn=learn,
                  next_goal=lambda obs, goal, next_obs: goal_transition(obs, goal, next_obs, dims),
                  env_action=lambda a: to_env_action(env, a),
                  heads=attack_heads(learner, lambda p: p[0].learner, lambda p, obs: inputs(obs, p[1])))



# -- the run ---------------------------------------------------------------------------------------


def make_train(config: HIROConfig, env: Env) -> Trainer:
    """Builds the hierarchical run of `config` on the bare `env` (which must declare
    `hierarchy`; continuous actions)."""
    if env.discrete_actions:
        raise ValueError(f"HIRO's TD3 worker needs continuous actions; env {env.name!r} has discrete actions")
    hier = env.hierarchy
    if hier is None:
        raise ValueError(f"env {env.name!r} declares no hierarchy (Env.hierarchy); HIRO needs its goal space")
    worker = make_hiro_worker(config, env, hier)
    manager = make_manager(config, env, hier)
    return make_trainer(manager, worker, env, config.num_envs, config.segment_steps, hier.goal_size,
                        config.chunk_steps, config.total_steps)
