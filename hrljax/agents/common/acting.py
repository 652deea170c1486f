"""Acting: episode statistics, a deterministic evaluator, policies with a memory (`WithMemory`)
and exploration schedules.

`to_env_action` (mapping a normalised action to an env's box) is defined in
`hrljax.envs.base`, below the agents, and stays importable from here: every agent imports it
from this module."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from flax import struct

from hrljax.envs.base import Env, to_env_action
from hrljax.envs.wrappers import TimeLimit, VmapWrapper

__all__ = ["EpisodeStats", "EvalResult", "WithMemory", "epsilon_greedy", "evaluate", "evaluate_trainer",
           "linear_epsilon", "to_env_action"]


class WithMemory(NamedTuple):
    """A policy with a memory: `step(obs, key, memory) -> (action, memory)`, every episode
    starting from `init` (a pytree of arrays for one episode, unbatched), or, with `begin`, from
    `begin(first_obs)`. For `hrljax.eval.episodes.seeds_episode_metrics` `step` takes the seed's
    parameters first: `step(params, obs, key, memory)`. `obs` is the whole State with `on_state`."""

    init: Any
    """The memory at an episode's first step (its shapes, when `begin` is given)."""
    step: Callable
    """One step: the action and the memory for the next step."""
    begin: Callable | None = None
    """Optional `begin(first_obs) -> memory` (one episode's, unbatched; no policy parameters): the
    memory computed once per episode from its reset observation, before the rollout's scan, so
    per-episode work (a global plan) is not redone inside every step (under `vmap` a `lax.cond`
    in the step evaluates both branches every step)."""

    def given(self, params: Any) -> WithMemory:
        """This policy with its parameters bound (one seed's): `step(obs, key, memory)`."""
        return WithMemory(init=self.init, step=lambda obs, key, memory: self.step(params, obs, key, memory),
                          begin=self.begin)


@struct.dataclass
class EpisodeStats:
    """Running per-env episode return, length and env-metric sums, and totals of the episodes
    that ended.

    Fields with shape [num_envs] are running; the `ended_*` scalars accumulate over finished
    episodes since the last `reset_totals` (a logging window). The env's per-step
    `State.metrics` named at `create` are summed per episode too, so training logs show
    e.g. the Panda's success and collision rates or the orchard's apples per episode.
    """

    ret: jax.Array
    """float32 [num_envs] return of the episode in progress."""
    length: jax.Array
    """int32 [num_envs] steps of the episode in progress."""
    ended: jax.Array
    """float32 [] episodes finished in the window."""
    ended_return: jax.Array
    """float32 [] sum of their returns."""
    ended_length: jax.Array
    """float32 [] sum of their lengths."""
    running: dict = struct.field(default_factory=dict)
    """float32 [num_envs] per tracked metric: its sum over the episode in progress."""
    ended_metrics: dict = struct.field(default_factory=dict)
    """float32 [] per tracked metric: the sum of its per-episode sums over the window's episodes."""

    @classmethod
    def create(cls, num_envs: int, metrics: tuple[str, ...] = ()) -> EpisodeStats:
        """All zeros, tracking the env metrics named in `metrics`."""
        z = jnp.zeros(())
        return cls(jnp.zeros(num_envs), jnp.zeros(num_envs, jnp.int32), z, z, z,
                   running={k: jnp.zeros(num_envs) for k in metrics}, ended_metrics={k: z for k in metrics})

    def update(self, reward: jax.Array, done: jax.Array, metrics: dict | None = None) -> EpisodeStats:
        """Adds one step's `reward` and `done` (float32 [num_envs]) and the env's `metrics`
        (a dict of float32 [num_envs] holding at least the tracked names)."""
        ret, length = self.ret + reward, self.length + 1
        running = {k: v + metrics[k] for k, v in self.running.items()} if self.running else {}
        return EpisodeStats(
            ret=jnp.where(done > 0, 0.0, ret),
            length=jnp.where(done > 0, 0, length),
            ended=self.ended + jnp.sum(done),
            ended_return=self.ended_return + jnp.sum(ret * done),
            ended_length=self.ended_length + jnp.sum(length * done),
            running={k: jnp.where(done > 0, 0.0, v) for k, v in running.items()},
            ended_metrics={k: self.ended_metrics[k] + jnp.sum(v * done) for k, v in running.items()},
        )

    def reset_totals(self) -> EpisodeStats:
        """Clears the window totals, keeping episodes in progress."""
        z = jnp.zeros(())
        return self.replace(ended=z, ended_return=z, ended_length=z,
                            ended_metrics={k: z for k in self.ended_metrics})

    def summary(self) -> dict[str, jax.Array]:
        """Mean return and length of the window's episodes, and `episode_<metric>`: the mean
        per-episode sum of each tracked metric (NaN when none ended)."""
        n = jnp.where(self.ended > 0, self.ended, jnp.nan)
        return {"episode_return": self.ended_return / n, "episode_length": self.ended_length / n,
                "episodes": self.ended, **{f"episode_{k}": v / n for k, v in self.ended_metrics.items()}}


class EvalResult(NamedTuple):
    """Outcome of an evaluation (`evaluate`, a hierarchy's `Trainer.evaluate`), one entry
    per episode."""

    returns: jax.Array
    """float32 [num_episodes] undiscounted return of each episode."""
    lengths: jax.Array
    """int32 [num_episodes] steps until the episode ended (or the limit)."""
    success: jax.Array
    """float32 [num_episodes] 1 where the task ended the episode (termination, not the time
    limit): reaching the goal on the Point envs and MountainCar."""


Observe = Callable[[Any, jax.Array, jax.Array], jax.Array]
"""`observe(params, obs [B, obs_dim], key) -> obs' [B, obs_dim]`: what a policy sees instead of
the true observation (an attack, `hrljax.attacks`)."""


def evaluate(env: Env, policy: Callable[[Any, jax.Array], jax.Array], params: Any, key: jax.Array,
             num_episodes: int, env_params: Any = None, observe: Observe | None = None) -> EvalResult:
    """Runs `num_episodes` episodes in parallel with a deterministic `policy(params, obs)`.

    `env` is the bare env; each episode runs to its first `done` or the env's time limit,
    without auto-reset, and the loop stops once every episode has ended. `env_params` (the
    env's `default_params` when None) are shared by all episodes and
    may be traced, so sweeping them does not recompile. `observe` corrupts the observation the
    policy sees at step t with the key `fold_in(fold_in(key, 1), t)`. Deterministic for a
    given `key`.
    """
    stack = VmapWrapper(TimeLimit(env), num_episodes)
    state = stack.reset(key, env_params)
    k_observe = jax.random.fold_in(key, 1)

    def body(carry):
        state, ret, length, success, alive, t = carry
        obs = state.obs if observe is None else observe(params, state.obs, jax.random.fold_in(k_observe, t))
        state = stack.step(state, policy(params, obs))
        ret = ret + alive * state.reward
        length = length + alive.astype(jnp.int32)
        success = jnp.maximum(success, alive * state.done * (1.0 - state.info["truncation"]))
        alive = alive * (1.0 - state.done)
        return state, ret, length, success, alive, t + 1

    def cond(carry):
        return (carry[-1] < stack.episode_length) & jnp.any(carry[-2] > 0)

    z = jnp.zeros(num_episodes)
    init = (state, z, jnp.zeros(num_episodes, jnp.int32), z, jnp.ones(num_episodes), jnp.zeros((), jnp.int32))
    _, ret, length, success, _, _ = jax.lax.while_loop(cond, body, init)
    return EvalResult(ret, length, success)


def evaluate_trainer(trainer: Any, env: Env, state: Any, key: jax.Array, num_episodes: int) -> EvalResult:
    """`num_episodes` greedy episodes of a trained `state`: through the trainer's own
    `evaluate` where it has one (hierarchies), else `evaluate` of its `act` (`trainer`:
    a `Trainer`)."""
    if trainer.evaluate is not None:
        return trainer.evaluate(state, key, num_episodes)
    return evaluate(env, trainer.act, state, key, num_episodes)


def linear_epsilon(steps: jax.Array, start: float, end: float, duration: float) -> jax.Array:
    """float32 [] ε after `steps` env steps: linear from `start` to `end` over `duration`
    steps, then `end` (CleanRL's `linear_schedule`; `duration <= 0` gives `end` at once)."""
    frac = jnp.clip(jnp.asarray(steps, jnp.float32) / max(float(duration), 1e-9), 0.0, 1.0)
    return jnp.float32(start) + frac * jnp.float32(end - start)


def epsilon_greedy(key: jax.Array, q_values: jax.Array, epsilon: jax.Array) -> jax.Array:
    """int32 [...] actions: per row, uniform with probability `epsilon`, else `argmax` of
    `q_values` float32 [..., num_actions]."""
    k_coin, k_rand = jax.random.split(key)
    shape, num_actions = q_values.shape[:-1], q_values.shape[-1]
    random = jax.random.randint(k_rand, shape, 0, num_actions, jnp.int32)
    greedy = jnp.argmax(q_values, axis=-1).astype(jnp.int32)
    return jnp.where(jax.random.uniform(k_coin, shape) < epsilon, random, greedy)
