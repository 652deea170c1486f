"""Double DQN trained end to end under `jit`, in the shape of `hrljax.agents.ddpg.train`.

`make_train(config, env)` returns a `Trainer` whose `init(key)` builds the whole
`DQNState` and whose `chunk(state)` advances it by `config.chunk_steps` env steps —
each an ε-greedy vectorised env step, a replay write, then `updates_per_step` gradient updates
once `learning_starts` env steps have been taken — as one compiled `lax.scan`. `train(key)`
runs every chunk inside one jit, and `jax.vmap(train)` trains several seeds at once.

The target network follows CleanRL's scheme: every `target_update_every` updates it moves to
`polyak(target, online, tau)`, so `tau = 1` is a hard copy every `target_update_every`
updates and `target_update_every = 1` with a small `tau` is a soft (Polyak) update.

`linear_epsilon` and `epsilon_greedy` are also the tabular agent's exploration
(`hrljax.agents.qlearning`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct

from hrljax.agents.common.acting import EpisodeStats, epsilon_greedy, linear_epsilon
from hrljax.agents.common.checks import check_chunk_multiple, check_fields
from hrljax.agents.common.replay import ReplayBuffer, replay_add, replay_init, replay_sample, transition
from hrljax.agents.common.targets import polyak
from hrljax.agents.common.trainer import Trainer
from hrljax.agents.dqn import losses
from hrljax.agents.dqn.networks import init_params, make_networks
from hrljax.attacks import Heads
from hrljax.batching import seed_schedule
from hrljax.envs.base import Env
from hrljax.envs.wrappers import wrap
from hrljax.validation import validate


@dataclasses.dataclass(frozen=True)
class DQNConfig:
    """Double-DQN hyperparameters; defaults from CleanRL's `dqn_jax.py` (its CartPole settings),
    except where a field's docstring names another source."""

    num_envs: int = 1
    """Environments stepped in parallel (one vectorised step adds `num_envs` transitions)."""
    total_steps: int = 500_000
    """Env steps to train for, summed over the parallel envs (CleanRL `total_timesteps`)."""
    chunk_steps: int = 1_000
    """Env steps per compiled chunk (a multiple of `num_envs`); the host logs between chunks."""
    learning_starts: int = 10_000
    """Env steps taken before gradient updates begin (CleanRL)."""
    batch_size: int = 128
    """Transitions per gradient update (CleanRL)."""
    buffer_size: int = 10_000
    """Replay capacity [transitions], >= `num_envs` (CleanRL)."""
    gamma: float = 0.99
    """Discount factor (CleanRL)."""
    lr: float = 2.5e-4
    """Adam learning rate (CleanRL)."""
    hidden: tuple[int, ...] = (120, 84)
    """Hidden widths of the Q network (CleanRL's `QNetwork`)."""
    epsilon_start: float = 1.0
    """Exploration rate at step 0 (CleanRL `start_e`)."""
    epsilon_end: float = 0.05
    """Exploration rate after the decay (CleanRL `end_e`)."""
    exploration_fraction: float = 0.5
    """Fraction of `total_steps` over which ε decays linearly from start to end (CleanRL)."""
    updates_per_step: int = 1
    """Gradient updates after each vectorised env step. CleanRL trains once every 10 env steps;
    here 1 per vectorised step is the least."""
    target_update_every: int = 500
    """Gradient updates between target-network updates (CleanRL updates it every 500 env steps,
    the same cadence at one update per env step)."""
    tau: float = 1.0
    """Fraction of the online weights the target takes at each target update, in (0, 1]:
    1 is a hard copy (CleanRL); a small value with `target_update_every = 1` is Polyak averaging."""
    loss: str = "mse"
    """TD loss: `"mse"` (CleanRL) or `"huber"` (δ = 1; SB3 and Mnih et al. 2015)."""
    double_q: bool = True
    """Double-DQN target (van Hasselt et al. 2016): the online net picks the next action, the target
    net values it. False gives CleanRL's `max_a Q_target(s', a)`."""

    def __post_init__(self):
        validate(self)  # types, finiteness and each field's range (hrljax.validation)
        check_fields(
            self,
            positive=["num_envs", "total_steps", "chunk_steps", "batch_size", "buffer_size", "lr",
                      "updates_per_step", "target_update_every"],
            unit=["gamma", "epsilon_start", "epsilon_end", "exploration_fraction"],
            nonnegative=["learning_starts"],
            choices={"loss": ("mse", "huber")},
        )
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"tau must be in (0, 1], got {self.tau!r}")
        if any(int(w) < 1 for w in self.hidden):
            raise ValueError(f"hidden widths must be >= 1, got {self.hidden!r}")
        check_chunk_multiple(self)
        if self.buffer_size < self.num_envs:
            raise ValueError(f"buffer_size ({self.buffer_size}) must be >= num_envs ({self.num_envs})")


@struct.dataclass
class DQNState:
    """Everything a DQN run holds; checkpointing this pytree resumes the run exactly."""

    params: Any
    """Online Q-network parameters."""
    target_params: Any
    """Target Q-network parameters."""
    opt_state: Any
    """Adam state of the online parameters."""
    buffer: ReplayBuffer
    """On-device replay buffer (actions int32)."""
    env_state: Any
    """Batched env State [num_envs]."""
    episodes: EpisodeStats
    """Running episode statistics for logging."""
    key: jax.Array
    """The run's PRNG key (split every step; never reused)."""
    steps: jax.Array
    """int32 [] env steps taken so far (summed over envs)."""
    updates: jax.Array
    """int32 [] gradient updates so far."""


def _make_update(config: DQNConfig, nets: Any, tx: optax.GradientTransformation):
    """`update(ts, key) -> (ts, {"loss", "q"})`: one gradient update on a replay batch, then the
    target update when it is due."""

    def update(ts: DQNState, key: jax.Array):
        """One gradient update, then the target update when it is due."""
        batch = replay_sample(ts.buffer, key, config.batch_size)
        (loss, q), grads = jax.value_and_grad(losses.q_loss, has_aux=True)(
            ts.params, ts.target_params, batch, nets, config.gamma, config.loss, config.double_q)
        updates, opt_state = tx.update(grads, ts.opt_state, ts.params)
        params = optax.apply_updates(ts.params, updates)
        count = ts.updates + 1
        target = jax.lax.cond(seed_schedule(count % config.target_update_every == 0),
                              lambda: polyak(ts.target_params, params, config.tau),
                              lambda: ts.target_params)
        ts = ts.replace(params=params, target_params=target, opt_state=opt_state, updates=count)
        return ts, {"loss": loss, "q": q}

    return update


# 62 lines: the closures share the network, optimiser and env stack it builds; split, they would travel as arguments
def make_train(config: DQNConfig, env: Env) -> Trainer:
    """Builds the double-DQN run of `config` on the bare discrete-action `env`."""
    if not env.discrete_actions:
        raise ValueError(f"DQN needs discrete actions; env {env.name!r} has continuous actions")
    stack = wrap(env, batch_size=config.num_envs)
    obs_dim, num_actions = env.observation_size, env.action_size
    nets = make_networks(num_actions, tuple(config.hidden))
    tx = optax.adam(config.lr)
    decay_steps = config.exploration_fraction * config.total_steps

    def init(key: jax.Array) -> DQNState:
        k_net, k_env, key = jax.random.split(key, 3)
        params = init_params(nets, k_net, obs_dim)
        env_state = stack.reset(k_env)
        actions = jnp.zeros((config.num_envs,), jnp.int32)
        one = jax.tree.map(lambda x: x[0], transition(env_state, actions, env_state))
        return DQNState(
            params=params, target_params=params, opt_state=tx.init(params),
            buffer=replay_init(one, config.buffer_size), env_state=env_state,
            episodes=EpisodeStats.create(config.num_envs), key=key,
            steps=jnp.zeros((), jnp.int32), updates=jnp.zeros((), jnp.int32),
        )

    update = _make_update(config, nets, tx)

    def env_step(ts: DQNState, _):
        key, k_act, k_update = jax.random.split(ts.key, 3)
        epsilon = linear_epsilon(ts.steps, config.epsilon_start, config.epsilon_end, decay_steps)
        action = epsilon_greedy(k_act, nets.q.apply(ts.params, ts.env_state.obs), epsilon)
        next_state = stack.step(ts.env_state, action)
        buffer = replay_add(ts.buffer, transition(ts.env_state, action, next_state))
        ts = ts.replace(key=key, env_state=next_state, buffer=buffer,
                        episodes=ts.episodes.update(next_state.reward, next_state.done),
                        steps=ts.steps + config.num_envs)

        def learn(ts):
            ts, logs = jax.lax.scan(update, ts, jax.random.split(k_update, config.updates_per_step))
            return ts, jax.tree.map(jnp.mean, logs)

        nan = jnp.float32(jnp.nan)
        ts, logs = jax.lax.cond(seed_schedule(ts.steps >= config.learning_starts), learn,
                                lambda ts: (ts, {"loss": nan, "q": nan}), ts)
        return ts, {**logs, "epsilon": epsilon}

    def chunk(ts: DQNState):
        ts = ts.replace(episodes=ts.episodes.reset_totals())
        ts, logs = jax.lax.scan(env_step, ts, None, length=config.chunk_steps // config.num_envs)
        metrics = {k: jnp.nanmean(v) for k, v in logs.items()}
        metrics.update(ts.episodes.summary(), steps=ts.steps)
        return ts, metrics

    num_chunks = -(-config.total_steps // config.chunk_steps)

    def train(key: jax.Array):
        return jax.lax.scan(lambda ts, _: chunk(ts), init(key), None, length=num_chunks)

    def act(ts: DQNState, obs: jax.Array) -> jax.Array:
        """Greedy action indices int32 [...] for `obs` float32 [..., obs_dim]."""
        return jnp.argmax(nets.q.apply(ts.params, obs), axis=-1).astype(jnp.int32)

    return Trainer(init=init, chunk=chunk, train=train, act=act, num_chunks=num_chunks, networks=nets,
                   heads=Heads(output=lambda ts, obs: nets.q.apply(ts.params, obs), discrete=True))
