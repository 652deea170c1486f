"""The hierarchical rollout: any `Manager` over any `Worker`.

One segment is one manager decision per env followed by `c` worker steps (the inner
`lax.scan`); a chunk is a `lax.scan` over segments. Within a segment:

1. the manager proposes a goal (or a worker index) for every env;
2. each step the worker acts on `(obs, goal)`, the batched env steps, the worker learns from
   the step (`WorkerStep`), and the goal moves on by the worker's `next_goal` (HIRO's
   `h`; the identity for selectors);
3. an env whose episode ends resets (auto-reset) and the manager is asked again for the new
   episode's goal at once; the rest of that segment belongs to no manager transition;
4. after `c` steps the manager learns from the `Segment`.

The same functions drive evaluation (`make_evaluate`: no learning, greedy choices), so a
trained hierarchy is tested exactly as it acted. An `Observe` hook decides what each level
sees (the attacks of `hrljax.attacks` corrupt the two views together or apart); learning
and the goal transition `h` always use the true observations.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from flax import struct

from hrljax.agents.common.acting import EpisodeStats, EvalResult, WithMemory
from hrljax.agents.common.replay import transition
from hrljax.agents.common.trainer import Trainer
from hrljax.agents.hrl.protocol import Manager, Segment, WorkerView
from hrljax.envs.base import Env
from hrljax.envs.wrappers import TimeLimit, VmapWrapper, wrap


@struct.dataclass
class WorkerStep:
    """One worker step of B envs, leaves [B, ...] (what a worker learns from)."""

    obs: jax.Array
    """float32 [B, obs_dim] — observation before the step."""
    goal: jax.Array
    """float32 [B, goal_size] — the goal (or worker index) the step was taken for."""
    action: jax.Array
    """float32 [B, act_dim] — normalised action in [−1, 1]."""
    reward: jax.Array
    """float32 [B] — env reward."""
    next_obs: jax.Array
    """float32 [B, obs_dim] — true next observation (the final one when the episode ended)."""
    next_goal: jax.Array
    """float32 [B, goal_size] — the goal carried on to `next_obs` (`Worker.next_goal`)."""
    terminal: jax.Array
    """float32 [B] — 1 on true termination (not truncation)."""
    done: jax.Array
    """float32 [B] — 1 where the episode ended for any reason."""


class Worker(NamedTuple):
    """The acting level as pure functions over its state pytree."""

    init: Callable[[jax.Array], Any]
    """`init(key) -> worker state`."""
    explore: Callable[[Any, jax.Array, jax.Array, jax.Array, jax.Array], jax.Array]
    """`explore(wstate, obs [B, obs_dim], goal [B, g], key, steps) -> action [B, act_dim]` in [−1, 1]."""
    act: Callable[[Any, jax.Array, jax.Array], jax.Array]
    """`act(wstate, obs [..., obs_dim], goal [..., g]) -> action [..., act_dim]`, deterministic."""
    learn: Callable[[Any, WorkerStep, jax.Array, jax.Array], tuple[Any, dict]]
    """`learn(wstate, step, key, steps) -> (wstate, logs)` after every env step."""
    next_goal: Callable[[jax.Array, jax.Array, jax.Array], jax.Array]
    """`next_goal(obs, goal, next_obs) -> goal` [B, g]: HIRO's `h`, or the identity."""
    env_action: Callable[[jax.Array], jax.Array]
    """Normalised action [B, act_dim] → the env's action [B, env act_dim]."""
    heads: Any = None
    """`hrljax.attacks.Heads` over `(wstate, goal)` for gradient attacks (e.g. HIRO's
    actor and critic); None: attacks differentiate `act` alone (targeted only)."""


class Levels(NamedTuple):
    """A hierarchy's two levels as `Trainer` carries them
    (`Trainer.levels`), for evaluations that change what each level sees."""

    manager: Manager
    """The manager's functions (`manager.heads` for gradient attacks)."""
    worker: Worker
    """The worker's functions (`worker.act` is differentiable in the observation)."""
    segment_steps: int
    """c: env steps per manager decision."""


@struct.dataclass
class HierarchyState:
    """Everything a hierarchical run holds; checkpointing it resumes every level exactly."""

    manager: Any
    """Manager state (parameters, buffers, memory)."""
    worker: Any
    """Worker state."""
    env_state: Any
    """Batched env State [num_envs]."""
    goal: jax.Array
    """float32 [num_envs, goal_size] — the goal each env's worker follows now."""
    episodes: EpisodeStats
    """Running episode statistics (env reward) for logging."""
    key: jax.Array
    """The run's PRNG key (split at every use)."""
    steps: jax.Array
    """int32 [] env steps taken so far (summed over envs)."""


Observe = Callable[["HierarchyState", jax.Array, jax.Array], tuple[jax.Array, jax.Array]]
"""`observe(hs, obs [B, obs_dim], goal [B, goal_size]) -> (manager_view, worker_view)`, both
[B, obs_dim]: what the manager and the worker see at the current step (`hs.steps` is the same
for the manager's decision and the worker's first step, so a hook that draws its noise from
`hs.steps` gives both the same draw). `goal` is the goal the worker holds at that moment."""


def see_true(hs: HierarchyState, obs: jax.Array, goal: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The default `Observe`: both levels see the true observation."""
    return obs, obs


def _where_rows(mask: jax.Array, new: jax.Array, old: jax.Array) -> jax.Array:
    return jnp.where(jnp.reshape(mask > 0, mask.shape + (1,) * (new.ndim - mask.ndim)), new, old)


# one function over 60 lines: the segment's numbered steps (module docstring) read in order in one place
def make_segment(manager: Manager, worker: Worker, stack: Env, c: int, learn: bool = True,
                 observe: Observe = see_true, fresh_goals: bool = True):
    """`segment(hs) -> (hs, logs)`: one manager decision and `c` worker steps (module doc).

    `stack` is the batched env (`hrljax.envs.wrappers.wrap`; auto-resetting in training).
    With `learn=False` nothing learns and both levels act greedily (evaluation); `observe`
    gives each level's view of the observation (`Observe`). `fresh_goals=False` skips
    step 3's new goal after an episode ends (right without auto-reset, where an ended episode
    never acts again; it saves a manager query per step).
    """

    def segment(hs: HierarchyState):
        key, k_goal, k_learn, k_inner = jax.random.split(hs.key, 4)
        obs0 = hs.env_state.obs
        seen0 = observe(hs, obs0, hs.goal)[0]
        goal0 = (manager.propose(hs.manager, seen0, k_goal, hs.steps) if learn
                 else manager.act(hs.manager, seen0, k_goal))
        B = obs0.shape[0]
        zeros = jnp.zeros(B)

        def inner(carry, k):
            hs, goal, alive, reward, next_obs, terminal, done, ep_ret = carry
            k_act, k_wlearn, k_new = jax.random.split(k, 3)
            obs = hs.env_state.obs
            seen = observe(hs, obs, goal)[1]
            action = (worker.explore(hs.worker, seen, goal, k_act, hs.steps) if learn
                      else worker.act(hs.worker, seen, goal))
            nxt = stack.step(hs.env_state, worker.env_action(action))
            tr = transition(hs.env_state, action, nxt)
            next_goal = worker.next_goal(obs, goal, tr.next_obs)
            steps = hs.steps + B
            wstate, wlogs = hs.worker, {}
            if learn:
                wstate, wlogs = worker.learn(hs.worker, WorkerStep(
                    obs=obs, goal=goal, action=action, reward=tr.reward, next_obs=tr.next_obs,
                    next_goal=next_goal, terminal=tr.terminal, done=nxt.done), k_wlearn, steps)
            ended = alive * nxt.done
            ep_ret_now = hs.episodes.ret + tr.reward
            record = (obs, action, alive)
            carry = (
                hs.replace(worker=wstate, env_state=nxt, steps=steps,
                           episodes=hs.episodes.update(nxt.reward, nxt.done, nxt.metrics)),
                next_goal,
                alive * (1.0 - nxt.done),
                reward + alive * tr.reward,
                _where_rows(ended, tr.next_obs, next_obs),
                jnp.where(ended > 0, tr.terminal, terminal),
                jnp.maximum(done, ended),
                jnp.where(ended > 0, ep_ret_now, ep_ret),
            )
            if fresh_goals:  # a new episode gets its own goal at once (no transition for the rest of the segment)
                hs2 = carry[0]
                seen_new = observe(hs2, nxt.obs, next_goal)[0]
                fresh = (manager.propose(hs2.manager, seen_new, k_new, steps) if learn
                         else manager.act(hs2.manager, seen_new, k_new))
                carry = (hs2, _where_rows(nxt.done, fresh, next_goal), *carry[2:])
            return carry, (record, wlogs)

        init = (hs.replace(goal=goal0), goal0, jnp.ones(B), zeros, obs0, zeros, zeros, hs.episodes.ret)
        (hs, goal, alive, reward, next_obs, terminal, done, ep_ret), ((w_obs, w_act, mask), wlogs) = \
            jax.lax.scan(inner, init, jax.random.split(k_inner, c))
        next_obs = _where_rows(alive, hs.env_state.obs, next_obs)
        seg = Segment(obs=obs0, goal=goal0, reward=reward, next_obs=next_obs, terminal=terminal, done=done,
                      worker_obs=jnp.swapaxes(w_obs, 0, 1), worker_action=jnp.swapaxes(w_act, 0, 1),
                      mask=jnp.swapaxes(mask, 0, 1), episode_return=jnp.where(done > 0, ep_ret, hs.episodes.ret))
        mstate, mlogs = hs.manager, {}
        if learn:
            view = WorkerView(act=lambda o, g, w=hs.worker: worker.act(w, o, g))
            mstate, mlogs = manager.learn(hs.manager, seg, view, k_learn, hs.steps)
        logs = {**{k: jnp.nanmean(v) for k, v in wlogs.items()}, **mlogs}
        return hs.replace(manager=mstate, goal=goal, key=key), (logs, seg)

    return segment


def _no_act(hs, obs):
    """A hierarchy's `Trainer.act` unless it gives one: its action depends on its current goal."""
    raise NotImplementedError("a hierarchy acts with internal goals: use greedy_policy(trainer.levels, ...) "
                              "or Trainer.evaluate")


def acts_on_observation(trainer: Trainer) -> bool:
    """Whether `trainer.act(state, obs)` is the whole greedy policy: a flat agent, or a
    selector that decides every step. Otherwise act through `greedy_policy`."""
    levels = trainer.levels
    return levels is None or (levels.segment_steps == 1 and trainer.act is not _no_act)


def greedy_policy(levels: Levels, obs_size: int, goal_size: int):
    """A hierarchy's greedy policy one env step at a time, as a
    `WithMemory` for `seeds_episode_metrics`
    (`step(hs, obs [obs_dim], key, memory)`, `hs` one seed's `HierarchyState`).

    It acts as `make_evaluate` does: the manager decides (`manager.act`, given the step's
    key) at an episode's steps 0, c, 2c, …; in between the goal moves on by the worker's
    `next_goal` (HIRO's h; the identity for selectors); the worker acts greedily on
    `(obs, goal)`. The memory is `(goal [goal_size], t, previous obs [obs_size])`, so per-step
    evaluations (the orchard's metrics, videos) take HIRO and selectors with `c > 1`."""
    manager, worker, c = levels

    def step(hs, obs, key, memory):
        goal, t, previous = memory
        carried = worker.next_goal(previous[None], goal[None], obs[None])[0]
        decided = manager.act(hs.manager, obs[None], key)[0]
        goal = jnp.where(t % c == 0, decided, carried)
        action = worker.env_action(worker.act(hs.worker, obs[None], goal[None]))[0]
        return action, (goal, t + 1, obs)

    init = (jnp.zeros(goal_size, jnp.float32), jnp.zeros((), jnp.int32), jnp.zeros(obs_size, jnp.float32))
    return WithMemory(init=init, step=step)


def make_trainer(manager: Manager, worker: Worker, env: Env, num_envs: int, c: int, goal_size: int,
                 chunk_steps: int, total_steps: int, act: Callable | None = None,
                 segment_metrics: Callable[[Segment], dict] | None = None) -> Trainer:
    """The `Trainer` of any hierarchy on the bare `env`.

    `init` builds a `HierarchyState` (goals start at 0), `chunk` is a `lax.scan` of
    `chunk_steps / (num_envs · c)` segments returning float32 [] metrics (the levels' logs
    averaged over the chunk, NaN-skipping; `episode_return`, `episode_length`, `episodes`,
    `episode_<metric>` for the env's `episode_metrics`, `steps`; plus
    `segment_metrics(segments [S, B])` if given), `evaluate` is `make_evaluate`. `act(hs, obs)`
    defaults to raising: a hierarchy's action depends on its current goal, so evaluate through
    `Trainer.evaluate` or `greedy_policy`.
    """
    stack = wrap(env, batch_size=num_envs)
    segment = make_segment(manager, worker, stack, c)
    num_chunks = -(-total_steps // chunk_steps)

    def init(key: jax.Array) -> HierarchyState:
        k_manager, k_worker, k_env, key = jax.random.split(key, 4)
        return HierarchyState(manager=manager.init(k_manager), worker=worker.init(k_worker),
                              env_state=stack.reset(k_env), goal=jnp.zeros((num_envs, goal_size), jnp.float32),
                              episodes=EpisodeStats.create(num_envs, env.episode_metrics), key=key,
                              steps=jnp.zeros((), jnp.int32))

    def chunk(hs: HierarchyState):
        hs = hs.replace(episodes=hs.episodes.reset_totals())
        hs, (logs, segs) = jax.lax.scan(lambda hs, _: segment(hs), hs, None, length=chunk_steps // (num_envs * c))
        metrics = {k: jnp.nanmean(v).astype(jnp.float32) for k, v in logs.items()}
        if segment_metrics is not None:
            metrics.update(segment_metrics(segs))
        metrics.update({k: jnp.asarray(v, jnp.float32) for k, v in hs.episodes.summary().items()})
        metrics["steps"] = hs.steps.astype(jnp.float32)
        return hs, metrics

    def train(key: jax.Array):
        return jax.lax.scan(lambda hs, _: chunk(hs), init(key), None, length=num_chunks)

    return Trainer(init=init, chunk=chunk, train=train, act=act or _no_act, num_chunks=num_chunks,
                   evaluate=make_evaluate(manager, worker, env, c), levels=Levels(manager, worker, c))


def make_evaluate(manager: Manager, worker: Worker, env: Env, c: int):
    """`evaluate(hs, key, num_episodes, env_params=None, observe=see_true) -> EvalResult`:
    greedy episodes of the hierarchy in `hs` on fresh copies of the bare `env` (time limit,
    no auto-reset; an episode counts its steps until it first ends; the loop stops once all have
    ended). `env_params` (shared, may be traced: sweeping them does not recompile) default to
    the env's; `observe` (`Observe`) corrupts what the levels see. Deterministic for a
    given key."""

    def evaluate(hs: HierarchyState, key: jax.Array, num_episodes: int, env_params: Any = None,
                 observe: Observe = see_true) -> EvalResult:
        stack = VmapWrapper(TimeLimit(env), num_episodes)
        k_reset, k_run = jax.random.split(key)
        env_state = stack.reset(k_reset, env_params)
        run = hs.replace(env_state=env_state, episodes=EpisodeStats.create(num_episodes), key=k_run,
                         goal=jnp.zeros((num_episodes,) + hs.goal.shape[1:], hs.goal.dtype))
        segment = make_segment(manager, worker, stack, c, learn=False, observe=observe, fresh_goals=False)
        segments = -(-env.episode_length // c)

        def body(carry):
            run, ret, length, success, alive, i = carry
            run, (_, seg) = segment(run)
            ret = ret + alive * seg.reward
            length = length + (alive * jnp.sum(seg.mask, axis=-1)).astype(jnp.int32)
            success = jnp.maximum(success, alive * seg.terminal)
            alive = alive * (1.0 - seg.done)
            return run, ret, length, success, alive, i + 1

        def cond(carry):
            return (carry[-1] < segments) & jnp.any(carry[-2] > 0)

        z = jnp.zeros(num_episodes)
        init = (run, z, jnp.zeros(num_episodes, jnp.int32), z, jnp.ones(num_episodes), jnp.zeros((), jnp.int32))
        _, ret, length, success, _, _ = jax.lax.while_loop(cond, body, init)
        return EvalResult(ret, length, success)

    return evaluate
