"""HIRO (Nachum et al. 2018) and the dissertation's manager variants, trained end to end under `jit`.

A goal-setting hierarchy on `hrljax.agents.hrl.rollout`: a TD3 worker follows relative
goals on the env's declared goal dimensions (`Env.hierarchy`), rewarded
`−‖s + g − s'‖` (`.goals`), and one of these managers sets a goal every `c` steps:

==================  ======================================================================
`manager`         what sets the goals (docs/studies/hrl.md)
==================  ======================================================================
`"td3"`           HIRO's TD3 manager on the env reward, with off-policy goal relabelling
`"dqn"`           a double DQN over the 11 × 11 vertices of a grid on the goal space
`"random"`        uniform goals in the goal space (deterministic, nothing learned)
`"pheromone"`     the weighted successor states of the 5 best episodes (`.pheromone`)
`"blend"`         pheromone mixed with uniform goals, the uniform share decaying 1 → 0
==================  ======================================================================

`freeze_worker_at` (`hiro_frozen`) stops the worker's updates for good once its
100-episode average env return exceeds the threshold; `worker_pretrain_steps` keeps the
manager frozen while the worker learns first. Both replay buffers live on the device; the
whole state (both levels, buffers, env, keys) is one pytree, checkpointed as a unit.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from hrljax.agents.common.acting import epsilon_greedy, linear_epsilon, to_env_action
from hrljax.agents.common.checks import check_fields
from hrljax.agents.common.noise import gaussian_noise
from hrljax.agents.common.replay import ReplayBuffer, Transition, replay_add, replay_init, replay_sample
from hrljax.agents.common.targets import polyak
from hrljax.agents.common.trainer import Trainer
from hrljax.agents.ddpg.learner import LearnerState, attack_heads, make_learner
from hrljax.agents.dqn import losses as dqn_losses
from hrljax.agents.dqn.networks import init_params as dqn_init_params
from hrljax.agents.dqn.networks import make_networks as dqn_networks
from hrljax.agents.hrl.goals import from_goal, goal_transition, intrinsic_reward, relabel, to_goal
from hrljax.agents.hrl.protocol import Manager, Segment, WorkerView, no_learning
from hrljax.agents.hrl.rollout import Worker, WorkerStep, make_trainer
from hrljax.attacks import Heads
from hrljax.batching import seed_schedule
from hrljax.envs.base import Env, Hierarchy

MANAGERS = ("td3", "dqn", "random", "pheromone", "blend")
"""Valid values of `HIROConfig.manager`."""


@dataclasses.dataclass(frozen=True)
class HIROConfig:
    """HIRO hyperparameters. Defaults: the dissertation's Point settings (the HRL adversarial study, docs/studies/hrl.md:
    2×128 hidden, actor Adam 1e-4, batch 64, buffers 100k, γ 0.99, τ 0.005, target noise 0.2
    clipped 0.5, policy delay 2, c = 10, raw manager reward) where it gives them; HIRO's original
    code for the rest (critic Adam 1e-3, twin critics, Gaussian exploration σ 0.1 for Point, 10
    relabelling candidates). Both levels use the same learner settings."""

    manager: str = "td3"
    """Who sets goals: one of `MANAGERS` (module docstring)."""
    num_envs: int = 16
    """Environments stepped in parallel."""
    total_steps: int = 1_000_000
    """Env steps to train for, summed over the parallel envs."""
    chunk_steps: int = 8_000
    """Env steps per compiled chunk; a multiple of `num_envs * segment_steps`."""
    segment_steps: int = 10
    """c: env steps per manager decision (HIRO and the dissertation: 10)."""
    learning_starts: int = 10_000
    """Env steps of uniform random worker actions and goals before either level updates (the
    dissertation warms up for 100–200 episodes; 10k steps is 20 PointMaze episodes)."""
    worker_pretrain_steps: int = 0
    """Env steps, after `learning_starts`, in which only the worker learns (manager frozen)."""
    freeze_worker_at: float | None = None
    """Freeze the worker once its 100-episode average env return exceeds this (docs/studies/hrl.md: 70)."""
    manager_reward_scale: float = 1.0
    """Factor on the summed env reward of a segment (the dissertation: 1; HIRO's code: 0.1)."""
    manager_preact_penalty: float = 0.0
    """TD3 manager: weight of a penalty on its actor's pre-tanh goal output (mean square; 0: off,
    as in HIRO and the dissertation). A goal deep in the tanh's saturation gets no gradient back.
    Measured on PointPush (5 seeds, 320k steps, experiments/README.md): 0.1 keeps the goals inside
    the maze but solves no seed."""
    scale_inputs: bool = False
    """Feed every network (both levels) its view of the observation mapped affinely from the
    env's declared observation box to [−1, 1] (`Env.observation_bounds`); goals stay in metres.
    Off (the dissertation and HIRO feed raw observations), the Point envs' time input t/10
    spans [0, 50] while the positions span a few metres. Measured on PointPush (5 seeds, 600k
    steps, experiments/README.md): no seed solved; the best peaked at 59."""
    correction: bool = True
    """HIRO's off-policy correction of sampled manager goals (TD3 manager only)."""
    correction_samples: int = 8
    """Gaussian candidates besides the stored goal and the achieved delta (docs/studies/hrl.md: 8)."""
    batch_size: int = 64
    """Transitions per gradient update, both levels."""
    buffer_size: int = 100_000
    """Replay capacity of each level [transitions]. Measured on PointPush with the noise decay of
    300k steps (5 seeds, 600k steps, experiments/README.md): 1M (in effect the worker's only: the
    manager stored 60k) did worse than 100k, best peak 59 against 92; so did the worker's at 20k
    (best peak 42)."""
    manager_buffer_size: int | None = None
    """Replay capacity of a learned goal-setter (TD3, DQN) [its transitions, one per
    `segment_steps` env steps]; None: `buffer_size`. At `buffer_size` the manager keeps 10×
    more env steps of history than the worker (1M against 100k at c = 10): every goal since the
    start, from policies that left PointPush's unobserved block elsewhere. At 10k (as much history
    as the worker's) PointPush did no better: best peak 67 against 92 (experiments/README.md)."""
    gamma: float = 0.99
    """Discount of both levels."""
    tau: float = 0.005
    """Polyak rate of the target networks."""
    actor_lr: float = 1e-4
    """Adam learning rate of the actors."""
    critic_lr: float = 1e-3
    """Adam learning rate of the critics (HIRO's code: 1e-3; the dissertation: 1e-4). Measured on
    PointMaze, 5 seeds (`benchmarks/hrl_point.json`): with 1e-3 all five pass 90 at 248k steps;
    with 1e-4 one of five by 600k."""
    actor_hidden: tuple[int, ...] = (128, 128)
    """Actor hidden widths."""
    critic_hidden: tuple[int, ...] = (128, 128)
    """Critic hidden widths."""
    twin_critics: bool = True
    """TD3's clipped double Q (both levels)."""
    policy_delay: int = 2
    """Critic updates per actor update."""
    target_noise: float = 0.2
    """TD3 target smoothing noise std."""
    target_noise_clip: float = 0.5
    """Clip of the target smoothing noise."""
    exploration_noise: float = 0.1
    """Gaussian exploration std in normalised units, worker actions and TD3 goals."""
    exploration_decay_steps: int = 0
    """Env steps, from the level's first update, over which that std falls linearly from
    `exploration_noise` to `exploration_noise_final` (0: constant, as HIRO's code; the
    dissertation's ε decays to 0). The PointPush schedule is in docs/studies/hrl.md."""
    exploration_noise_final: float = 0.0
    """The std once `exploration_decay_steps` have passed."""
    updates_per_step: int = 4
    """Worker updates per vectorised env step (`num_envs` = 16 transitions). HIRO's code makes
    one update per transition at each level; 4 per 16 (as `experiments/point_maze_td3.py`)
    is a quarter of that at a quarter of the cost. Measured on PointMaze, one seed: with 1 per
    16 no seed solved in 1M steps; with 4 per 16 the average passes 90 by 400k."""
    manager_updates: int = 4
    """Manager updates per segment (`num_envs` manager transitions); see `updates_per_step`."""
    dqn_grid: int = 11
    """DQN manager: goal vertices per goal dimension (docs/studies/hrl.md: 11 × 11 = 121)."""
    dqn_epsilon_steps: int = 100_000
    """DQN manager: env steps over which ε decays 1 → 0.05."""
    dqn_target_every: int = 100
    """DQN manager: updates between hard target copies."""
    pheromone_top_k: int = 5
    """Pheromone manager: best episodes kept (docs/studies/hrl.md: 5)."""
    blend_decay_steps: int = 200_000
    """Blend manager: env steps over which the uniform share ε decays 1 → 0."""

    def __post_init__(self):
        check_fields(
            self,
            positive=["num_envs", "total_steps", "chunk_steps", "segment_steps", "batch_size", "buffer_size",
                      "actor_lr", "critic_lr", "policy_delay", "updates_per_step", "manager_updates", "dqn_grid",
                      "dqn_epsilon_steps", "dqn_target_every", "pheromone_top_k", "blend_decay_steps"],
            unit=["gamma", "tau"],
            nonnegative=["learning_starts", "worker_pretrain_steps", "exploration_noise", "target_noise",
                         "target_noise_clip", "correction_samples", "manager_preact_penalty",
                         "exploration_decay_steps", "exploration_noise_final"],
            choices={"manager": MANAGERS},
        )
        per_chunk = self.num_envs * self.segment_steps
        if self.chunk_steps % per_chunk:
            raise ValueError(f"chunk_steps ({self.chunk_steps}) must be a multiple of num_envs * segment_steps "
                             f"({per_chunk})")
        if self.manager_buffer_size is not None and self.manager_buffer_size < 1:
            raise ValueError(f"manager_buffer_size={self.manager_buffer_size!r}: expected None or an integer >= 1")
        if self.dqn_grid < 2:
            raise ValueError(f"dqn_grid={self.dqn_grid!r}: expected an integer >= 2")


@dataclasses.dataclass(frozen=True)
class HIRODQNConfig(HIROConfig):
    """`hiro_dqn`: the DQN manager over 121 grid-vertex goals (the HRL adversarial study §3.6)."""

    manager: str = "dqn"
    """Who sets goals (see `HIROConfig`)."""


@dataclasses.dataclass(frozen=True)
class HIROFrozenConfig(HIROConfig):
    """`hiro_frozen`: HIRO whose worker freezes at a 100-episode average above 70 (docs/studies/hrl.md)."""

    freeze_worker_at: float | None = 70.0
    """Freeze the worker once its 100-episode average env return exceeds this."""


@dataclasses.dataclass(frozen=True)
class HIRORandomConfig(HIROConfig):
    """`hiro_random`: a uniform random goal every c steps (docs/studies/hrl.md)."""

    manager: str = "random"
    """Who sets goals (see `HIROConfig`)."""


@dataclasses.dataclass(frozen=True)
class HIROPheromoneConfig(HIROConfig):
    """`hiro_pheromone`: the pheromone manager (docs/studies/hrl.md)."""

    manager: str = "pheromone"
    """Who sets goals (see `HIROConfig`)."""


@dataclasses.dataclass(frozen=True)
class HIROBlendConfig(HIROConfig):
    """`hiro_blend`: pheromone blended with uniform goals, ε decaying (the HRL adversarial study eq. 5.1)."""

    manager: str = "blend"
    """Who sets goals (see `HIROConfig`)."""


# -- views -----------------------------------------------------------------------------------------


def _view(obs: jax.Array, index: tuple[int, ...] | None) -> jax.Array:
    return obs if index is None else obs[..., np.asarray(index)]


def _net_input(env: Env, index: tuple[int, ...] | None, scaled: bool) -> Callable[[jax.Array], jax.Array]:
    """`obs [..., env obs_dim] -> [..., n]`: what a level's networks see of the observation —
    its view (`index`), mapped from the env's declared box to [−1, 1] when `scaled`
    (`HIROConfig.scale_inputs`). ValueError names the env when its box is not finite."""
    if not scaled:
        return lambda obs: _view(obs, index)
    b = env.observation_bounds
    low, high = np.asarray(b.low, np.float64), np.asarray(b.high, np.float64)
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high > low)):
        raise ValueError(f"scale_inputs needs a finite observation box with high > low; env {env.name!r} "
                         f"declares low={low.tolist()} high={high.tolist()}")
    mid = _view(jnp.asarray((low + high) / 2, jnp.float32), index)
    half = _view(jnp.asarray((high - low) / 2, jnp.float32), index)
    return lambda obs: (_view(obs, index) - mid) / half


def manager_capacity(config: HIROConfig) -> int:
    """Replay capacity of a learned goal-setter [its transitions]: `manager_buffer_size`, else
    `buffer_size`."""
    return config.buffer_size if config.manager_buffer_size is None else config.manager_buffer_size


def _exploration_std(config: HIROConfig, steps: jax.Array, starts: int) -> jax.Array:
    """float32 [] — the Gaussian exploration std after `steps` env steps of a level that starts
    updating at `starts` (`HIROConfig.exploration_decay_steps`)."""
    if config.exploration_decay_steps <= 0:
        return jnp.float32(config.exploration_noise)
    return linear_epsilon(jnp.maximum(steps - starts, 0), config.exploration_noise, config.exploration_noise_final,
                          config.exploration_decay_steps)


def _uniform_goal(key: jax.Array, batch: int, hier: Hierarchy) -> jax.Array:
    b = hier.goal_bounds
    return jax.random.uniform(key, (batch, hier.goal_size), minval=b.low, maxval=b.high)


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


def make_hiro_worker(config: HIROConfig, env: Env, hier: Hierarchy) -> Worker:
    """HIRO's goal-following TD3 worker."""
    obs_dim = _view(jnp.zeros(env.observation_size), hier.worker_obs).shape[-1]
    act_dim = env.action_size
    learner = make_learner(config, obs_dim + hier.goal_size, act_dim)
    dims = hier.goal_dims
    B = config.num_envs
    seen = _net_input(env, hier.worker_obs, config.scale_inputs)

    def inputs(obs, goal):
        return jnp.concatenate([seen(obs), goal], axis=-1)

    def init(key):
        one = Transition(obs=jnp.zeros(obs_dim + hier.goal_size), action=jnp.zeros(act_dim), reward=jnp.zeros(()),
                         terminal=jnp.zeros(()), next_obs=jnp.zeros(obs_dim + hier.goal_size))
        return HIROWorkerState(learner=learner.init(key), buffer=replay_init(one, config.buffer_size),
                               episode_return=jnp.zeros(B), recent=jnp.zeros(100),
                               recent_count=jnp.zeros((), jnp.int32), frozen=jnp.zeros(()))

    def act(ws, obs, goal):
        return learner.act(ws.learner, inputs(obs, goal))

    def explore(ws, obs, goal, key, steps):
        k_rand, k_noise = jax.random.split(key)
        greedy = act(ws, obs, goal)
        sigma = _exploration_std(config, steps, config.learning_starts)
        noisy = jnp.clip(greedy + gaussian_noise(k_noise, greedy.shape, sigma), -1.0, 1.0)
        uniform = jax.random.uniform(k_rand, greedy.shape, minval=-1.0, maxval=1.0)
        return jnp.where(steps < config.learning_starts, uniform, noisy)

    def track(ws, step: WorkerStep):
        """The 100-episode ring of env returns and the freeze decision."""
        ret = ws.episode_return + step.reward
        ended = step.done > 0
        slot = (ws.recent_count + jnp.cumsum(ended) - 1) % 100
        recent = ws.recent.at[jnp.where(ended, slot, 100)].set(ret, mode="drop")
        count = ws.recent_count + jnp.sum(ended).astype(jnp.int32)
        frozen = ws.frozen
        if config.freeze_worker_at is not None:
            full = count >= 100
            frozen = jnp.maximum(frozen, (full & (jnp.mean(recent) > config.freeze_worker_at)).astype(jnp.float32))
        return ws.replace(episode_return=jnp.where(ended, 0.0, ret), recent=recent, recent_count=count,
                          frozen=frozen)

    def learn(ws, step: WorkerStep, key, steps):
        tr = Transition(obs=inputs(step.obs, step.goal), action=step.action,
                        reward=intrinsic_reward(step.obs, step.goal, step.next_obs, dims),
                        terminal=step.terminal, next_obs=inputs(step.next_obs, step.next_goal))
        ws = track(ws.replace(buffer=replay_add(ws.buffer, tr)), step)

        def update(ws, k):
            k_batch, k_target = jax.random.split(k)
            ls, logs = learner.update(ws.learner, replay_sample(ws.buffer, k_batch, config.batch_size), k_target)
            return ws.replace(learner=ls), logs

        nan = jnp.float32(jnp.nan)
        skip = {"critic_loss": nan, "actor_loss": nan, "q": nan}
        ws, logs = jax.lax.cond((steps >= config.learning_starts) & (ws.frozen == 0),
                                lambda ws: _repeat(update, ws, key, config.updates_per_step),
                                lambda ws: (ws, skip), ws)
        return ws, {f"worker_{k}": v for k, v in logs.items()} | {
            "worker_intrinsic_reward": jnp.mean(tr.reward), "worker_frozen": ws.frozen}

    return Worker(init=init, explore=explore, act=act, learn=learn,
                  next_goal=lambda obs, goal, next_obs: goal_transition(obs, goal, next_obs, dims),
                  env_action=lambda a: to_env_action(env, a),
                  heads=attack_heads(learner, lambda p: p[0].learner, lambda p, obs: inputs(obs, p[1])))


# -- managers --------------------------------------------------------------------------------------


@struct.dataclass
class ManagerStep:
    """One stored manager transition with what off-policy correction needs."""

    obs: jax.Array
    """float32 [obs_dim] — manager view at the decision."""
    action: jax.Array
    """float32 [goal_size] normalised goal in [−1, 1], or int32 [] goal index (DQN)."""
    reward: jax.Array
    """float32 [] — scaled env reward of the segment."""
    terminal: jax.Array
    """float32 [] — true termination inside the segment."""
    next_obs: jax.Array
    """float32 [obs_dim] — manager view at the segment's end."""
    worker_obs: jax.Array
    """float32 [c, env obs_dim] — full observations of the segment's steps."""
    worker_action: jax.Array
    """float32 [c, act_dim] — the worker's normalised actions."""
    mask: jax.Array
    """float32 [c] — steps belonging to the segment."""
    start: jax.Array
    """float32 [env obs_dim] — full observation at the decision (for the achieved delta)."""
    end: jax.Array
    """float32 [env obs_dim] — full observation at the segment's end."""


@struct.dataclass
class TD3ManagerState:
    """HIRO's manager level."""

    learner: LearnerState
    """Actor–critic over (manager obs → normalised goal)."""
    buffer: ReplayBuffer
    """Manager transitions (`ManagerStep`)."""


def _manager_step(seg: Segment, action: jax.Array, seen: Callable[[jax.Array], jax.Array],
                  scale: float) -> ManagerStep:
    return ManagerStep(obs=seen(seg.obs), action=action, reward=scale * seg.reward,
                       terminal=seg.terminal, next_obs=seen(seg.next_obs),
                       worker_obs=seg.worker_obs, worker_action=seg.worker_action, mask=seg.mask,
                       start=seg.obs, end=seg.next_obs)


def _repeat(update, state, key: jax.Array, n: int):
    """`n` successive `update(state, key_i)` (a scan); logs averaged over them."""
    state, logs = jax.lax.scan(update, state, jax.random.split(key, n))
    return state, jax.tree.map(jnp.nanmean, logs)


def _example_step(env: Env, hier: Hierarchy, c: int, action: jax.Array) -> ManagerStep:
    """A zero `ManagerStep` with `action`'s shape and dtype (shapes for a replay buffer)."""
    n, a = env.observation_size, env.action_size
    seg = Segment(obs=jnp.zeros((1, n)), goal=jnp.zeros((1, hier.goal_size)), reward=jnp.zeros(1),
                  next_obs=jnp.zeros((1, n)), terminal=jnp.zeros(1), done=jnp.zeros(1),
                  worker_obs=jnp.zeros((1, c, n)), worker_action=jnp.zeros((1, c, a)), mask=jnp.zeros((1, c)),
                  episode_return=jnp.zeros(1))
    return jax.tree.map(lambda x: x[0], _manager_step(seg, action[None], lambda o: _view(o, hier.manager_obs), 1.0))


def make_td3_manager(config: HIROConfig, env: Env, hier: Hierarchy) -> Manager:
    """HIRO's TD3 manager with off-policy correction (docs/studies/hrl.md)."""
    obs_dim = _view(jnp.zeros(env.observation_size), hier.manager_obs).shape[-1]
    learner = make_learner(config, obs_dim, hier.goal_size, preact_penalty=config.manager_preact_penalty)
    seen = _net_input(env, hier.manager_obs, config.scale_inputs)
    bounds = hier.goal_bounds
    starts = config.learning_starts + config.worker_pretrain_steps
    c = config.segment_steps

    def init(key):
        one = _example_step(env, hier, c, jnp.zeros(hier.goal_size))
        return TD3ManagerState(learner=learner.init(key), buffer=replay_init(one, manager_capacity(config)))

    def act(ms, obs, key):
        return to_goal(learner.act(ms.learner, seen(obs)), bounds)

    def propose(ms, obs, key, steps):
        k_rand, k_noise = jax.random.split(key)
        greedy = learner.act(ms.learner, seen(obs))
        noisy = jnp.clip(greedy + gaussian_noise(k_noise, greedy.shape, _exploration_std(config, steps, starts)),
                         -1.0, 1.0)
        goal = to_goal(noisy, bounds)
        return jnp.where(steps < starts, _uniform_goal(k_rand, obs.shape[0], hier), goal)

    def learn(ms, seg: Segment, worker: WorkerView, key, steps):
        ms = ms.replace(buffer=replay_add(ms.buffer, _manager_step(seg, from_goal(seg.goal, bounds), seen,
                                                                    config.manager_reward_scale)))

        def update(ms, k):
            k_batch, k_fix, k_target = jax.random.split(k, 3)
            b = replay_sample(ms.buffer, k_batch, config.batch_size)
            action = b.action
            if config.correction:
                goal = relabel(to_goal(b.action, bounds), b.worker_obs, b.worker_action, b.mask, b.end,
                               worker.act, bounds, hier.goal_dims, k_fix, config.correction_samples)
                action = from_goal(goal, bounds)
            batch = Transition(obs=b.obs, action=action, reward=b.reward, terminal=b.terminal, next_obs=b.next_obs)
            ls, logs = learner.update(ms.learner, batch, k_target)
            logs["relabelled"] = jnp.mean(jnp.any(jnp.abs(action - b.action) > 1e-6, axis=-1))
            return ms.replace(learner=ls), logs

        nan = jnp.float32(jnp.nan)
        skip = {"critic_loss": nan, "actor_loss": nan, "q": nan, "relabelled": nan}
        ms, logs = jax.lax.cond(seed_schedule(steps >= starts), lambda ms: _repeat(update, ms, key, config.manager_updates),
                                lambda ms: (ms, skip), ms)
        return ms, {f"manager_{k}": v for k, v in logs.items()}

    return Manager(init=init, propose=propose, act=act, learn=learn,
                   heads=attack_heads(learner, lambda ms: ms.learner, lambda ms, obs: seen(obs)))


def grid_goals(hier: Hierarchy, per_dim: int) -> np.ndarray:
    """float32 [per_dim ** goal_size, goal_size]: the vertices of a regular grid over the goal
    space (docs/studies/hrl.md: 11 per dimension on a 2-D goal space gives the DQN manager's 121 goals)."""
    b = hier.goal_bounds
    axes = [np.linspace(lo, hi, per_dim, dtype=np.float32) for lo, hi in zip(b.low, b.high)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, hier.goal_size)


@struct.dataclass
class DQNManagerState:
    """The DQN manager: Q-network over the grid goals, its target, optimiser and replay."""

    params: Any
    """Online Q-network parameters."""
    target_params: Any
    """Target Q-network parameters."""
    opt_state: Any
    """Adam state."""
    buffer: ReplayBuffer
    """Manager transitions with int32 goal indices."""
    updates: jax.Array
    """int32 [] updates so far."""


def make_dqn_manager(config: HIROConfig, env: Env, hier: Hierarchy) -> Manager:
    """The dissertation's DQN manager: double DQN over the grid-vertex goals (docs/studies/hrl.md)."""
    goals = jnp.asarray(grid_goals(hier, config.dqn_grid))
    obs_dim = _view(jnp.zeros(env.observation_size), hier.manager_obs).shape[-1]
    nets = dqn_networks(goals.shape[0], tuple(config.critic_hidden))
    seen = _net_input(env, hier.manager_obs, config.scale_inputs)
    tx = optax.adam(config.critic_lr)
    starts = config.learning_starts + config.worker_pretrain_steps
    c = config.segment_steps

    def nearest(goal):
        return jnp.argmin(jnp.sum((goal[:, None, :] - goals[None]) ** 2, axis=-1), axis=-1).astype(jnp.int32)

    def init(key):
        params = dqn_init_params(nets, key, obs_dim)
        one = _example_step(env, hier, c, jnp.zeros((), jnp.int32))
        return DQNManagerState(params=params, target_params=params, opt_state=tx.init(params),
                               buffer=replay_init(one, manager_capacity(config)), updates=jnp.zeros((), jnp.int32))

    def act(ms, obs, key):
        q = nets.q.apply(ms.params, seen(obs))
        return goals[jnp.argmax(q, axis=-1)]

    def propose(ms, obs, key, steps):
        eps = linear_epsilon(steps, 1.0, 0.05, config.dqn_epsilon_steps)
        eps = jnp.where(steps < starts, 1.0, eps)
        index = epsilon_greedy(key, nets.q.apply(ms.params, seen(obs)), eps)
        return goals[index]

    def learn(ms, seg: Segment, worker: WorkerView, key, steps):
        ms = ms.replace(buffer=replay_add(ms.buffer, _manager_step(seg, nearest(seg.goal), seen,
                                                                    config.manager_reward_scale)))

        def update(ms, k):
            b = replay_sample(ms.buffer, k, config.batch_size)
            batch = Transition(obs=b.obs, action=b.action, reward=b.reward, terminal=b.terminal, next_obs=b.next_obs)
            (loss, q), grads = jax.value_and_grad(dqn_losses.q_loss, has_aux=True)(
                ms.params, ms.target_params, batch, nets, config.gamma, "mse", True)
            upd, opt_state = tx.update(grads, ms.opt_state, ms.params)
            params = optax.apply_updates(ms.params, upd)
            count = ms.updates + 1
            target = jax.lax.cond(seed_schedule(count % config.dqn_target_every == 0), lambda: polyak(ms.target_params, params, 1.0),
                                  lambda: ms.target_params)
            return ms.replace(params=params, target_params=target, opt_state=opt_state, updates=count), \
                {"loss": loss, "q": q}

        nan = jnp.float32(jnp.nan)
        ms, logs = jax.lax.cond(seed_schedule(steps >= starts), lambda ms: _repeat(update, ms, key, config.manager_updates),
                                lambda ms: (ms, {"loss": nan, "q": nan}), ms)
        return ms, {f"manager_{k}": v for k, v in logs.items()}

    return Manager(init=init, propose=propose, act=act, learn=learn,
                   heads=Heads(output=lambda ms, obs: nets.q.apply(ms.params, seen(obs)),
                               discrete=True))


def make_random_manager(hier: Hierarchy) -> Manager:
    """A uniform goal in the goal space at every decision (docs/studies/hrl.md), in training and evaluation."""

    def goal(ms, obs, key, steps=None):
        return _uniform_goal(key, obs.shape[0], hier)

    return Manager(init=lambda key: jnp.zeros(()), propose=goal, act=goal, learn=no_learning, learns=False)


def make_manager(config: HIROConfig, env: Env, hier: Hierarchy) -> Manager:
    """The manager `config.manager` names."""
    if config.manager == "td3":
        return make_td3_manager(config, env, hier)
    if config.manager == "dqn":
        return make_dqn_manager(config, env, hier)
    if config.manager == "random":
        return make_random_manager(hier)
    from hrljax.agents.hrl.pheromone import make_pheromone_manager

    return make_pheromone_manager(hier, config.num_envs, config.segment_steps, env.episode_length,
                                  config.pheromone_top_k,
                                  config.blend_decay_steps if config.manager == "blend" else None)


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
