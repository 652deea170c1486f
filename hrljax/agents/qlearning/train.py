"""Tabular Q-learning trained end to end under `jit`, with the same `Trainer` interface
as the deep agents (`hrljax.agents.dqn.train`).

Observations are discretised into `config.buckets` cells per dimension over the env's declared
`observation_bounds` (`Discretiser`); the table `Q` is float32 [*buckets, num_actions].
Each env step of `chunk` is an ε-greedy vectorised step of `num_envs` envs followed by the
update `Q[s, a] += α (r + γ (1 − terminal) max_a' Q[s', a'] − Q[s, a])` for each env, where
`s'` is the cell of the TRUE next observation (`info["final_obs"]`), so time-limit ends
bootstrap and only real terminations cut the target.

The `num_envs` updates of one vectorised step are applied **sequentially** (a `lax.scan` over
the envs, in env order), exactly as if one agent had seen the transitions one after another. A
scatter-add of TD errors all computed from the same table would instead multiply the step size
by the number of envs that share a cell (all of them, on the probes), which overshoots for
`α · num_envs > 1`.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from hrljax.agents.common.acting import EpisodeStats, epsilon_greedy, linear_epsilon
from hrljax.agents.common.checks import check_chunk_multiple, check_fields
from hrljax.agents.common.replay import transition
from hrljax.agents.common.trainer import Trainer
from hrljax.envs.base import Env
from hrljax.envs.wrappers import wrap


@dataclasses.dataclass(frozen=True)
class QLearningConfig:
    """Tabular Q-learning hyperparameters; buckets and final ε from the navigation study (docs/studies/mountain_car.md), α and γ
    from common MountainCar tabular practice (the seed prints neither)."""

    num_envs: int = 1
    """Environments stepped in parallel (the navigation study runs one)."""
    total_steps: int = 5_000_000
    """Env steps to train for, summed over the parallel envs."""
    chunk_steps: int = 10_000
    """Env steps per compiled chunk (a multiple of `num_envs`); the host logs between chunks."""
    buckets: tuple[int, ...] = (12, 12)
    """Cells per observation dimension (the navigation study: 12×12 over MountainCar's (position, velocity));
    its length must equal the env's observation size."""
    bucket_rule: str = "uniform"
    """`"uniform"`: equal-width cells `floor(n·(x − low)/(high − low))`; `"round"`: the navigation study's
    `round((n − 1)·(x − low)/(high − low))` (grid points, half-width end cells). Both clip to
    `[0, n − 1]`."""
    alpha: float = 0.1
    """Step size α in (0, 1] (common MountainCar practice)."""
    gamma: float = 0.99
    """Discount factor (common MountainCar practice)."""
    epsilon_start: float = 1.0
    """Exploration rate at step 0."""
    epsilon_end: float = 0.01
    """Exploration rate after the decay (the navigation study's log ends at ε 0.01)."""
    exploration_fraction: float = 0.5
    """Fraction of `total_steps` over which ε decays linearly from start to end."""
    initial_q: float = 0.0
    """Initial value of every table entry (0 is optimistic for MountainCar's −1 rewards)."""

    def __post_init__(self):
        check_fields(self, positive=["num_envs", "total_steps", "chunk_steps"],
                     unit=["gamma", "epsilon_start", "epsilon_end", "exploration_fraction"],
                     choices={"bucket_rule": ("uniform", "round")})
        if len(self.buckets) == 0 or any(int(n) < 1 for n in self.buckets):
            raise ValueError(f"buckets must be a non-empty tuple of ints >= 1, got {self.buckets!r}")
        if not 0.0 < self.alpha <= 1.0:
            raise ValueError(f"alpha must be in (0, 1], got {self.alpha!r}")
        check_chunk_multiple(self)


@dataclasses.dataclass(frozen=True, eq=False)
class Discretiser:
    """Maps observations float32 [..., d] to grid cells int32 [..., d] over the box [low, high]."""

    low: np.ndarray
    """float32 [d] lower bounds (the env's `observation_bounds.low`)."""
    high: np.ndarray
    """float32 [d] upper bounds."""
    buckets: tuple[int, ...]
    """Cells per dimension, length d."""
    rule: str = "uniform"
    """`"uniform"` or `"round"` (see `QLearningConfig.bucket_rule`)."""

    def __call__(self, obs: jax.Array) -> jax.Array:
        """int32 [..., d] cell indices, each in `[0, buckets[i] − 1]` (out-of-box values clip)."""
        n = jnp.asarray(self.buckets, jnp.float32)
        span = np.where(self.high > self.low, self.high - self.low, 1.0).astype(np.float32)
        scaled = (jnp.asarray(obs, jnp.float32) - self.low) / span
        cell = jnp.floor(n * scaled) if self.rule == "uniform" else jnp.round((n - 1.0) * scaled)
        return jnp.clip(cell, 0.0, n - 1.0).astype(jnp.int32)

    def index(self, obs: jax.Array) -> tuple[jax.Array, ...]:
        """The cell as a tuple of d int32 [...] arrays, for indexing a table `Q[index]`."""
        cell = self(obs)
        return tuple(cell[..., i] for i in range(len(self.buckets)))


@struct.dataclass
class QLearningState:
    """Everything a tabular run holds; checkpointing this pytree resumes the run exactly."""

    q: jax.Array
    """float32 [*buckets, num_actions] action-value table."""
    env_state: Any
    """Batched env State [num_envs]."""
    episodes: EpisodeStats
    """Running episode statistics for logging."""
    key: jax.Array
    """The run's PRNG key (split every step; never reused)."""
    steps: jax.Array
    """int32 [] env steps taken so far (summed over envs)."""


def q_update(q: jax.Array, cell: jax.Array, action: jax.Array, reward: jax.Array, terminal: jax.Array,
             next_cell: jax.Array, alpha: float | jax.Array, gamma: float | jax.Array):
    """Applies B Q-learning updates one after another (in batch order).

    Args:
      q: float32 [*buckets, A] table.
      cell: int32 [B, d] cells of the observations; next_cell: int32 [B, d] of the true next ones.
      action: int32 [B]; reward: float32 [B]; terminal: float32 [B] (1.0 on true terminations).
      alpha, gamma: step size and discount (may be traced).

    Returns:
      `(q, td)`: the updated table and float32 [B] TD errors
      `r + γ (1 − terminal) max_a' Q[s', a'] − Q[s, a]`, each against the table as left by the
      updates before it.
    """
    def one(q, item):
        s, a, r, term, s_next = item
        here = tuple(s) + (a,)
        td = r + gamma * (1.0 - term) * jnp.max(q[tuple(s_next)]) - q[here]
        return q.at[here].add(alpha * td), td

    return jax.lax.scan(one, q, (cell, action.astype(jnp.int32), reward, terminal, next_cell))


def make_train(config: QLearningConfig, env: Env) -> Trainer:
    """Builds the tabular Q-learning run of `config` on the bare discrete-action `env`;
    `Trainer.networks` is the `Discretiser`."""
    if not env.discrete_actions:
        raise ValueError(f"tabular Q-learning needs discrete actions; env {env.name!r} has continuous actions")
    if len(config.buckets) != env.observation_size:
        raise ValueError(f"buckets {config.buckets!r} need one entry per observation dimension of env "
                         f"{env.name!r} ({env.observation_size})")
    stack = wrap(env, batch_size=config.num_envs)
    bounds = env.observation_bounds
    grid = Discretiser(bounds.low, bounds.high, tuple(int(n) for n in config.buckets), config.bucket_rule)
    decay_steps = config.exploration_fraction * config.total_steps

    def init(key: jax.Array) -> QLearningState:
        k_env, key = jax.random.split(key)
        q = jnp.full(grid.buckets + (env.action_size,), config.initial_q, jnp.float32)
        return QLearningState(q=q, env_state=stack.reset(k_env), episodes=EpisodeStats.create(config.num_envs),
                              key=key, steps=jnp.zeros((), jnp.int32))

    def env_step(ts: QLearningState, _):
        key, k_act = jax.random.split(ts.key)
        epsilon = linear_epsilon(ts.steps, config.epsilon_start, config.epsilon_end, decay_steps)
        action = epsilon_greedy(k_act, ts.q[grid.index(ts.env_state.obs)], epsilon)
        next_state = stack.step(ts.env_state, action)
        tr = transition(ts.env_state, action, next_state)
        q, td = q_update(ts.q, grid(tr.obs), tr.action, tr.reward, tr.terminal, grid(tr.next_obs),
                         config.alpha, config.gamma)
        ts = ts.replace(q=q, key=key, env_state=next_state,
                        episodes=ts.episodes.update(next_state.reward, next_state.done),
                        steps=ts.steps + config.num_envs)
        return ts, {"td_error": jnp.mean(jnp.abs(td)), "epsilon": epsilon}

    def chunk(ts: QLearningState):
        ts = ts.replace(episodes=ts.episodes.reset_totals())
        ts, logs = jax.lax.scan(env_step, ts, None, length=config.chunk_steps // config.num_envs)
        metrics = {k: jnp.mean(v) for k, v in logs.items()}
        metrics.update(ts.episodes.summary(), steps=ts.steps, q=jnp.mean(ts.q))
        return ts, metrics

    num_chunks = -(-config.total_steps // config.chunk_steps)

    def train(key: jax.Array):
        return jax.lax.scan(lambda ts, _: chunk(ts), init(key), None, length=num_chunks)

    def act(ts: QLearningState, obs: jax.Array) -> jax.Array:
        """Greedy action indices int32 [...] for `obs` float32 [..., obs_dim]."""
        return jnp.argmax(ts.q[grid.index(obs)], axis=-1).astype(jnp.int32)

    return Trainer(init=init, chunk=chunk, train=train, act=act, num_chunks=num_chunks, networks=grid)
