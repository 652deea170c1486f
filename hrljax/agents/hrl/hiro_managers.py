"""HIRO's goal-setters and their configs: the TD3 manager with off-policy correction, the
dissertation's DQN manager over grid goals, uniform random goals, pheromone and its blend
(docs/studies/hrl.md). Each config type is one kind of manager; `HIROConfig.manager` holds
one, and `make_manager` builds the manager its type names.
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

from hrljax.agents.common.acting import epsilon_greedy, linear_epsilon
from hrljax.agents.common.checks import check_fields
from hrljax.agents.common.noise import gaussian_noise
from hrljax.agents.common.replay import ReplayBuffer, Transition, replay_add, replay_init, replay_sample
from hrljax.agents.common.targets import polyak
from hrljax.agents.ddpg.learner import LearnerState, attack_heads, make_learner
from hrljax.agents.dqn import losses as dqn_losses
from hrljax.agents.dqn.networks import init_params as dqn_init_params
from hrljax.agents.dqn.networks import make_networks as dqn_networks
from hrljax.agents.hrl.goals import from_goal, relabel, to_goal
from hrljax.agents.hrl.levels import exploration_std, net_input, repeat, uniform_goal, view
from hrljax.agents.hrl.pheromone import make_pheromone_manager
from hrljax.agents.hrl.protocol import Manager, Segment, WorkerView, no_learning
from hrljax.agents.td3 import TD3LearnerConfig
from hrljax.attacks import Heads
from hrljax.batching import seed_schedule
from hrljax.envs.base import Env, Hierarchy
from hrljax.validation import validate

# -- configs ---------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class TD3ManagerConfig(TD3LearnerConfig):
    """HIRO's TD3 manager: a TD3 learner over (manager view → normalised goal), one transition per
    decision, plus its reward scale and off-policy correction. `updates_per_step` counts updates
    per decision (one segment of `num_envs` manager transitions); `learning_starts` is also the
    end of its uniform goals."""

    reward_scale: float = 1.0
    """Factor on the summed env reward of a segment (the dissertation: 1; HIRO's code: 0.1)."""
    preact_penalty: float = 0.0
    """Weight of a penalty on the actor's pre-tanh goal output (mean square; 0: off, as in HIRO and
    the dissertation). A goal deep in the tanh's saturation gets no gradient back. Measured on
    PointPush (5 seeds, 320k steps, experiments/README.md): 0.1 keeps the goals inside the maze
    but solves no seed."""
    correction: bool = True
    """HIRO's off-policy correction of sampled manager goals."""
    correction_samples: int = 8
    """Gaussian candidates besides the stored goal and the achieved delta (docs/studies/hrl.md: 8)."""

    def __post_init__(self):
        super().__post_init__()
        check_fields(self, nonnegative=["correction_samples", "preact_penalty"])


@dataclasses.dataclass(frozen=True)
class DQNManagerConfig:
    """The dissertation's DQN manager: a double DQN (MSE loss) over the vertices of a grid on the
    goal space, ε-greedy from the first step. Its own type rather than `DQNConfig`: ε decays over
    a number of steps (not a fraction of the run) and the target is copied every
    `target_every` updates, as the dissertation has it (the HRL adversarial study §3.6)."""

    learning_starts: int = 10_000
    """Env steps of uniform grid goals (ε = 1) before it updates."""
    batch_size: int = 64
    """Transitions per gradient update."""
    buffer_size: int = 100_000
    """Replay capacity [manager transitions, one per `segment_steps` env steps]."""
    updates_per_step: int = 4
    """Gradient updates per decision (one segment of `num_envs` manager transitions)."""
    gamma: float = 0.99
    """Discount per decision."""
    lr: float = 1e-3
    """Adam learning rate."""
    hidden: tuple[int, ...] = (128, 128)
    """Q-network hidden widths."""
    grid: int = 11
    """Goal vertices per goal dimension (docs/studies/hrl.md: 11 × 11 = 121)."""
    epsilon_steps: int = 100_000
    """Env steps over which ε decays 1 → 0.05."""
    target_every: int = 100
    """Updates between hard target copies."""
    reward_scale: float = 1.0
    """Factor on the summed env reward of a segment."""

    def __post_init__(self):
        validate(self)  # types, finiteness and each field's range (hrljax.validation)


@dataclasses.dataclass(frozen=True)
class PheromoneManagerConfig:
    """The pheromone manager (`.pheromone`): goals from the weighted successor states of the best
    episodes; with `blend_decay_steps`, mixed with uniform goals (the HRL adversarial study eq. 5.1)."""

    top_k: int = 5
    """Best episodes kept (docs/studies/hrl.md: 5)."""
    blend_decay_steps: int | None = None
    """Env steps over which the uniform share ε decays 1 → 0; None: the pure pheromone manager."""

    def __post_init__(self):
        validate(self)  # types, finiteness and each field's range (hrljax.validation)


@dataclasses.dataclass(frozen=True)
class RandomManagerConfig:
    """A uniform goal in the goal space at every decision: nothing to set."""


ManagerConfig = TD3ManagerConfig | DQNManagerConfig | PheromoneManagerConfig | RandomManagerConfig
"""Any manager's config; its type is its kind (`manager_kind`)."""

MANAGERS = ("td3", "dqn", "random", "pheromone", "blend")
"""The kinds of manager (`manager_kind`)."""


def manager_kind(config: Any) -> str:
    """`"td3"`, `"dqn"`, `"random"`, `"pheromone"` or `"blend"`: the kind a manager config's type
    (and, for the pheromone manager, its `blend_decay_steps`) names."""
    if isinstance(config, TD3ManagerConfig):
        return "td3"
    if isinstance(config, DQNManagerConfig):
        return "dqn"
    if isinstance(config, RandomManagerConfig):
        return "random"
    if isinstance(config, PheromoneManagerConfig):
        return "pheromone" if config.blend_decay_steps is None else "blend"
    raise ValueError(f"manager={config!r}: expected one of TD3ManagerConfig, DQNManagerConfig, "
                     "PheromoneManagerConfig, RandomManagerConfig")


# -- the learned managers' transitions -------------------------------------------------------------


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


def _manager_step(seg: Segment, action: jax.Array, seen: Callable[[jax.Array], jax.Array],
                  scale: float) -> ManagerStep:
    return ManagerStep(obs=seen(seg.obs), action=action, reward=scale * seg.reward,
                       terminal=seg.terminal, next_obs=seen(seg.next_obs),
                       worker_obs=seg.worker_obs, worker_action=seg.worker_action, mask=seg.mask,
                       start=seg.obs, end=seg.next_obs)


def _example_step(env: Env, hier: Hierarchy, c: int, action: jax.Array) -> ManagerStep:
    """A zero `ManagerStep` with `action`'s shape and dtype (shapes for a replay buffer)."""
    n, a = env.observation_size, env.action_size
    seg = Segment(obs=jnp.zeros((1, n)), goal=jnp.zeros((1, hier.goal_size)), reward=jnp.zeros(1),
                  next_obs=jnp.zeros((1, n)), terminal=jnp.zeros(1), done=jnp.zeros(1),
                  worker_obs=jnp.zeros((1, c, n)), worker_action=jnp.zeros((1, c, a)), mask=jnp.zeros((1, c)),
                  episode_return=jnp.zeros(1))
    return jax.tree.map(lambda x: x[0], _manager_step(seg, action[None], lambda o: view(o, hier.manager_obs), 1.0))


# -- TD3 -------------------------------------------------------------------------------------------


@struct.dataclass
class TD3ManagerState:
    """HIRO's manager level."""

    learner: LearnerState
    """Actor–critic over (manager obs → normalised goal)."""
    buffer: ReplayBuffer
    """Manager transitions (`ManagerStep`)."""


def make_td3_manager(config: Any, env: Env, hier: Hierarchy) -> Manager:
    """HIRO's TD3 manager with off-policy correction (docs/studies/hrl.md); `config` a
    `HIROConfig` whose `manager` is a `TD3ManagerConfig`."""
    mc = config.manager
    obs_dim = view(jnp.zeros(env.observation_size), hier.manager_obs).shape[-1]
    learner = make_learner(mc, obs_dim, hier.goal_size, preact_penalty=mc.preact_penalty)
    seen = net_input(env, hier.manager_obs, config.scale_inputs)
    bounds = hier.goal_bounds
    starts = mc.learning_starts

    def init(key):
        one = _example_step(env, hier, config.segment_steps, jnp.zeros(hier.goal_size))
        return TD3ManagerState(learner=learner.init(key), buffer=replay_init(one, mc.buffer_size))

    def act(ms, obs, key):
        return to_goal(learner.act(ms.learner, seen(obs)), bounds)

    def propose(ms, obs, key, steps):
        k_rand, k_noise = jax.random.split(key)
        greedy = learner.act(ms.learner, seen(obs))
        sigma = exploration_std(mc, steps, config.total_steps)
        noisy = jnp.clip(greedy + gaussian_noise(k_noise, greedy.shape, sigma), -1.0, 1.0)
        return jnp.where(steps < starts, uniform_goal(k_rand, obs.shape[0], hier), to_goal(noisy, bounds))

    def update(ms, k, worker: WorkerView):
        k_batch, k_fix, k_target = jax.random.split(k, 3)
        b = replay_sample(ms.buffer, k_batch, mc.batch_size)
        action = b.action
        if mc.correction:
            goal = relabel(to_goal(b.action, bounds), b.worker_obs, b.worker_action, b.mask, b.end,
                           worker.act, bounds, hier.goal_dims, k_fix, mc.correction_samples)
            action = from_goal(goal, bounds)
        batch = Transition(obs=b.obs, action=action, reward=b.reward, terminal=b.terminal, next_obs=b.next_obs)
        ls, logs = learner.update(ms.learner, batch, k_target)
        logs["relabelled"] = jnp.mean(jnp.any(jnp.abs(action - b.action) > 1e-6, axis=-1))
        return ms.replace(learner=ls), logs

    def learn(ms, seg: Segment, worker: WorkerView, key, steps):
        ms = ms.replace(buffer=replay_add(ms.buffer, _manager_step(seg, from_goal(seg.goal, bounds), seen,
                                                                    mc.reward_scale)))
        nan = jnp.float32(jnp.nan)
        skip = {"critic_loss": nan, "actor_loss": nan, "q": nan, "relabelled": nan}
        ms, logs = jax.lax.cond(seed_schedule(steps >= starts),
                                lambda ms: repeat(lambda m, k: update(m, k, worker), ms, key, mc.updates_per_step),
                                lambda ms: (ms, skip), ms)
        return ms, {f"manager_{k}": v for k, v in logs.items()}

    return Manager(init=init, propose=propose, act=act, learn=learn,
                   heads=attack_heads(learner, lambda ms: ms.learner, lambda ms, obs: seen(obs)))


# -- DQN -------------------------------------------------------------------------------------------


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


def make_dqn_manager(config: Any, env: Env, hier: Hierarchy) -> Manager:
    """The dissertation's DQN manager: double DQN over the grid-vertex goals (docs/studies/hrl.md);
    `config` a `HIROConfig` whose `manager` is a `DQNManagerConfig`."""
    mc = config.manager
    goals = jnp.asarray(grid_goals(hier, mc.grid))
    obs_dim = view(jnp.zeros(env.observation_size), hier.manager_obs).shape[-1]
    nets = dqn_networks(goals.shape[0], tuple(mc.hidden))
    seen = net_input(env, hier.manager_obs, config.scale_inputs)
    tx = optax.adam(mc.lr)
    starts = mc.learning_starts

    def nearest(goal):
        return jnp.argmin(jnp.sum((goal[:, None, :] - goals[None]) ** 2, axis=-1), axis=-1).astype(jnp.int32)

    def init(key):
        params = dqn_init_params(nets, key, obs_dim)
        one = _example_step(env, hier, config.segment_steps, jnp.zeros((), jnp.int32))
        return DQNManagerState(params=params, target_params=params, opt_state=tx.init(params),
                               buffer=replay_init(one, mc.buffer_size), updates=jnp.zeros((), jnp.int32))

    def act(ms, obs, key):
        return goals[jnp.argmax(nets.q.apply(ms.params, seen(obs)), axis=-1)]

    def propose(ms, obs, key, steps):
        eps = jnp.where(steps < starts, 1.0, linear_epsilon(steps, 1.0, 0.05, mc.epsilon_steps))
        return goals[epsilon_greedy(key, nets.q.apply(ms.params, seen(obs)), eps)]

    def update(ms, k):
        b = replay_sample(ms.buffer, k, mc.batch_size)
        batch = Transition(obs=b.obs, action=b.action, reward=b.reward, terminal=b.terminal, next_obs=b.next_obs)
        (loss, q), grads = jax.value_and_grad(dqn_losses.q_loss, has_aux=True)(
            ms.params, ms.target_params, batch, nets, mc.gamma, "mse", True)
        upd, opt_state = tx.update(grads, ms.opt_state, ms.params)
        params = optax.apply_updates(ms.params, upd)
        count = ms.updates + 1
        target = jax.lax.cond(seed_schedule(count % mc.target_every == 0),
                              lambda: polyak(ms.target_params, params, 1.0), lambda: ms.target_params)
        return ms.replace(params=params, target_params=target, opt_state=opt_state, updates=count), \
            {"loss": loss, "q": q}

    def learn(ms, seg: Segment, worker: WorkerView, key, steps):
        ms = ms.replace(buffer=replay_add(ms.buffer, _manager_step(seg, nearest(seg.goal), seen, mc.reward_scale)))
        nan = jnp.float32(jnp.nan)
        ms, logs = jax.lax.cond(seed_schedule(steps >= starts), lambda ms: repeat(update, ms, key, mc.updates_per_step),
                                lambda ms: (ms, {"loss": nan, "q": nan}), ms)
        return ms, {f"manager_{k}": v for k, v in logs.items()}

    return Manager(init=init, propose=propose, act=act, learn=learn,
                   heads=Heads(output=lambda ms, obs: nets.q.apply(ms.params, seen(obs)), discrete=True))


# -- deterministic goal-setters --------------------------------------------------------------------


def make_random_manager(hier: Hierarchy) -> Manager:
    """A uniform goal in the goal space at every decision (docs/studies/hrl.md), in training and evaluation."""

    def goal(ms, obs, key, steps=None):
        return uniform_goal(key, obs.shape[0], hier)

    return Manager(init=lambda key: jnp.zeros(()), propose=goal, act=goal, learn=no_learning, learns=False)


def make_manager(config: Any, env: Env, hier: Hierarchy) -> Manager:
    """The manager `config.manager` (a `HIROConfig`'s) is the config of."""
    kind = manager_kind(config.manager)
    if kind == "td3":
        return make_td3_manager(config, env, hier)
    if kind == "dqn":
        return make_dqn_manager(config, env, hier)
    if kind == "random":
        return make_random_manager(hier)
    return make_pheromone_manager(hier, config.num_envs, config.segment_steps, env.episode_length,
                                  config.manager.top_k, config.manager.blend_decay_steps)
