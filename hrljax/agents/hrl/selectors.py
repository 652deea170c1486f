"""The learning selectors (docs/studies/orchard.md): HDDPG's DDPG manager whose output range picks a
worker, and HPPO's PPO manager with a categorical over the workers, with the preference factors
that bias both (`hrljax.agents.hrl.select` builds the run around them).

Shapes: B = `num_envs`, K workers, `obs_dim` the env's observation size, N = the PPO
learner's `num_steps` (decisions per env in one rollout).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from hrljax.agents.common.gae import gae
from hrljax.agents.common.replay import ReplayBuffer, Transition, replay_add, replay_init, replay_sample
from hrljax.agents.ddpg.learner import LearnerState, attack_heads, make_learner
from hrljax.agents.ddpg.train import noise_std
from hrljax.agents.hrl.levels import repeat
from hrljax.agents.hrl.protocol import Manager, Segment, WorkerView, selected, selection
from hrljax.agents.ppo.losses import Batch
from hrljax.agents.ppo.networks import CategoricalActor, Networks, ValueCritic, log_prob_entropy
from hrljax.agents.ppo.update import ppo_optimizer, ppo_update
from hrljax.attacks import Heads
from hrljax.batching import seed_schedule

# -- output ranges with preference factors --------------------------------------------------------


def check_preferences(preferences: Sequence[float]) -> tuple[float, ...]:
    """`preferences` as a tuple of floats; ValueError unless non-empty, finite and all > 0."""
    prefs = tuple(float(p) for p in preferences)
    if not prefs or any(not (math.isfinite(p) and p > 0) for p in prefs):
        raise ValueError(f"preferences must be one finite factor > 0 per worker, got {tuple(preferences)!r}")
    return prefs


def range_edges(preferences: Sequence[float]) -> np.ndarray:
    """float32 [K + 1] edges `e_0 = −1 < e_1 < … < e_K = 1` of the K output ranges.

    `e_k = −1 + 2 Σ_{j<k} p_j / Σ_j p_j`: range k is `[e_k, e_{k+1})` (the last one also holds
    `u = 1`), of width `2 p_k / Σ p`.
    """
    p = np.asarray(check_preferences(preferences), np.float64)
    edges = -1.0 + 2.0 * np.concatenate([[0.0], np.cumsum(p)]) / np.sum(p)
    edges[-1] = 1.0
    return edges.astype(np.float32)


def select_from_output(u: jax.Array, preferences: Sequence[float]) -> jax.Array:
    """The worker index int32 [...] that a manager output `u` float32 [...] selects.

    `k` such that `e_k <= u < e_{k+1}` (`range_edges`); `u` below −1 gives 0, `u`
    at or above the inner edge `e_{K−1}` (including 1 and beyond) gives K − 1.
    """
    inner = jnp.asarray(range_edges(preferences)[1:-1])                          # [K - 1]
    u = jnp.asarray(u, jnp.float32)
    return jnp.sum(u[..., None] >= inner, axis=-1).astype(jnp.int32)


def resolve_preferences(preferences: Sequence[float] | None, workers: Sequence[Any] | int):
    """The preference factors a selector uses: `preferences` when given (one per worker), else
    the workers' own (`FrozenWorker.preference`; all 1 for `workers` given as a count K)."""
    if isinstance(workers, int | np.integer):
        count, own = int(workers), (1.0,) * int(workers)
    else:
        count, own = len(workers), tuple(w.preference for w in workers)
    if count < 1:
        raise ValueError(f"a selector needs at least one worker, got {count}")
    prefs = check_preferences(own if preferences is None else preferences)
    if len(prefs) != count:
        raise ValueError(f"preferences must have one factor per worker ({count}), got {tuple(preferences)!r}")
    return prefs


# -- HDDPG: a DDPG manager whose output range selects the worker ----------------------------------


@struct.dataclass
class DDPGSelectorState:
    """The HDDPG manager's networks and replay of decisions."""

    learner: LearnerState
    """Actor, critic, targets and optimiser states (act_dim 1: the output `u`)."""
    buffer: ReplayBuffer
    """Replay of `Transition`: obs float32 [obs_dim], action
    `u` float32 [1], segment reward float32 [], terminal float32 [], next_obs float32 [obs_dim]."""


def make_ddpg_selector(config: Any, obs_dim: int, workers: Sequence[Any] | int) -> Manager:
    """The HDDPG manager over `workers` (or a count K): a DDPG actor `u = μ(obs) ∈ [−1, 1]`
    whose range (`select_from_output`) picks the worker.

    `propose`: `u ~ U(−1, 1)` while `steps < learning_starts`, else
    `clip(μ(obs) + N(0, σ²), −1, 1)` with σ the learner's exploration std (`noise_std`).
    `act`: `u = μ(obs)`. `config`: a `SelectConfig` whose `learner` is a `DDPGLearnerConfig`.

    `learn` stores each env's decision `(obs, u, segment reward, next_obs, terminal)` and,
    from `learning_starts` on, makes `updates_per_step` DDPG updates on replay batches (the
    one DDPG/TD3 update, `hrljax.agents.ddpg.learner`).
    The `Segment` carries only the selected index k, not the
    `u` that chose it; since every `u` in range k executes the same worker, the stored `u`
    is drawn uniformly in range k — an equally true transition of the manager's MDP, which
    covers the whole range so the critic is fitted wherever the actor (and the bootstrap target
    `μ'(s')`) query it. Logs `manager_critic_loss`, `manager_actor_loss`, `manager_q`
    (NaN before learning starts).
    """
    lc = config.learner
    prefs = resolve_preferences(config.preferences, workers)
    edges = jnp.asarray(range_edges(prefs))
    learner = make_learner(lc, obs_dim, 1)

    def init(key: jax.Array) -> DDPGSelectorState:
        example = Transition(obs=jnp.zeros(obs_dim), action=jnp.zeros(1), reward=jnp.zeros(()),
                             terminal=jnp.zeros(()), next_obs=jnp.zeros(obs_dim))
        return DDPGSelectorState(learner=learner.init(key), buffer=replay_init(example, lc.buffer_size))

    def act(ms: DDPGSelectorState, obs: jax.Array, key: jax.Array) -> jax.Array:
        return selection(select_from_output(learner.act(ms.learner, obs)[..., 0], prefs))

    def propose(ms: DDPGSelectorState, obs: jax.Array, key: jax.Array, steps: jax.Array) -> jax.Array:
        k_uniform, k_noise = jax.random.split(key)
        greedy = learner.act(ms.learner, obs)[..., 0]
        noise = noise_std(lc, steps, config.total_steps) * jax.random.normal(k_noise, greedy.shape)
        noisy = jnp.clip(greedy + noise, -1.0, 1.0)
        uniform = jax.random.uniform(k_uniform, greedy.shape, minval=-1.0, maxval=1.0)
        u = jnp.where(steps < lc.learning_starts, uniform, noisy)
        return selection(select_from_output(u, prefs))

    def update(ms: DDPGSelectorState, key: jax.Array):
        k_batch, k_target = jax.random.split(key)
        ls, logs = learner.update(ms.learner, replay_sample(ms.buffer, k_batch, lc.batch_size), k_target)
        return ms.replace(learner=ls), logs

    def learn(ms: DDPGSelectorState, seg: Segment, worker: WorkerView, key: jax.Array, steps: jax.Array):
        k_u, k_update = jax.random.split(key)
        index = jnp.clip(selected(seg.goal), 0, len(prefs) - 1)
        low, high = edges[index], edges[index + 1]
        u = low + jax.random.uniform(k_u, index.shape) * (high - low)
        ms = ms.replace(buffer=replay_add(ms.buffer, Transition(
            obs=seg.obs, action=u[:, None], reward=seg.reward, terminal=seg.terminal, next_obs=seg.next_obs)))
        nan = jnp.float32(jnp.nan)
        ms, logs = jax.lax.cond(seed_schedule(steps >= lc.learning_starts),
                                lambda ms: repeat(update, ms, k_update, lc.updates_per_step),
                                lambda ms: (ms, {"critic_loss": nan, "actor_loss": nan, "q": nan}), ms)
        return ms, {f"manager_{k}": v for k, v in logs.items()}

    return Manager(init=init, propose=propose, act=act, learn=learn, learns=True,
                   heads=attack_heads(learner, lambda ms: ms.learner))


# -- HPPO: a PPO manager with a categorical over the workers -------------------------------------


class PreferenceCategorical(nn.Module):
    """`CategoricalActor` plus a fixed log-prior:
    `obs [..., obs_dim] → logits [..., K] + log_prior [K]`."""

    num_actions: int
    """K, the number of workers."""
    hidden: tuple[int, ...]
    """Hidden widths (tanh)."""
    log_prior: tuple[float, ...]
    """`log(p_k / Σ p)` per worker (all equal: no effect on the policy)."""

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        return CategoricalActor(self.num_actions, self.hidden)(obs) + jnp.asarray(self.log_prior, jnp.float32)


@struct.dataclass
class SegmentRollout:
    """The PPO manager's on-policy rollout: its last decisions, time-major, N (`num_steps`) slots per env."""

    obs: jax.Array
    """float32 [N, B, obs_dim] — observation at each decision."""
    action: jax.Array
    """int32 [N, B] — the selected worker index."""
    log_prob: jax.Array
    """float32 [N, B] — log π(action | obs) under the policy that chose it."""
    value: jax.Array
    """float32 [N, B] — V(obs) under the same parameters."""
    reward: jax.Array
    """float32 [N, B] — the segment's summed env reward."""
    done: jax.Array
    """float32 [N, B] — 1 where the episode ended inside the segment (stops GAE's recursion)."""
    terminal: jax.Array
    """float32 [N, B] — 1 where it truly terminated (no bootstrap)."""
    next_obs: jax.Array
    """float32 [N, B, obs_dim] — observation at the segment's end (the true final one)."""
    count: jax.Array
    """int32 [] — slots filled, in [0, N) between calls (the rollout is emptied when full)."""


@struct.dataclass
class PPOSelectorState:
    """The HPPO manager's parameters, optimiser and rollout."""

    actor: Any
    """Policy (`PreferenceCategorical`) parameters."""
    critic: Any
    """Value (`ValueCritic`) parameters."""
    opt: Any
    """Optimiser (grad clip + Adam) state over `{"actor": actor, "critic": critic}`."""
    rollout: SegmentRollout
    """Decisions since the last update."""
    updates: jax.Array
    """int32 [] minibatch updates so far."""


_PPO_LOGS = ("policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction")


def _empty_rollout(n: int, batch_envs: int, obs_dim: int) -> SegmentRollout:
    zeros = jnp.zeros((n, batch_envs))
    return SegmentRollout(obs=jnp.zeros((n, batch_envs, obs_dim)), action=zeros.astype(jnp.int32),
                          log_prob=zeros, value=zeros, reward=zeros, done=zeros, terminal=zeros,
                          next_obs=jnp.zeros((n, batch_envs, obs_dim)), count=jnp.zeros((), jnp.int32))


def _append(r: SegmentRollout, seg: Segment, index: jax.Array, log_prob: jax.Array,
            value: jax.Array) -> SegmentRollout:
    """`r` with the segment's decisions of the B envs in slot `r.count`."""
    i = r.count
    return r.replace(obs=r.obs.at[i].set(seg.obs), action=r.action.at[i].set(index),
                     log_prob=r.log_prob.at[i].set(log_prob), value=r.value.at[i].set(value),
                     reward=r.reward.at[i].set(seg.reward), done=r.done.at[i].set(seg.done),
                     terminal=r.terminal.at[i].set(seg.terminal), next_obs=r.next_obs.at[i].set(seg.next_obs),
                     count=i + 1)


def _selector_networks(config: Any, num_workers: int) -> Networks:
    prefs = resolve_preferences(config.preferences, num_workers)
    total = sum(prefs)
    log_prior = tuple(math.log(p / total) for p in prefs)
    lc = config.learner
    return Networks(actor=PreferenceCategorical(len(prefs), tuple(lc.actor_hidden), log_prior),
                    critic=ValueCritic(tuple(lc.critic_hidden)), discrete=True, normalise_obs=False)


def _rollout_update(ms: PPOSelectorState, key: jax.Array, nets: Networks, tx: Any, lc: Any):
    """GAE over the full rollout, then PPO's update (`ppo_update`, learner `lc`); empties the rollout."""
    r = ms.rollout
    advantage, target = gae(r.reward, r.value, nets.critic.apply(ms.critic, r.next_obs), r.terminal, r.done,
                            lc.gamma, lc.gae_lambda)
    batch = Batch(obs=r.obs, action=r.action, log_prob=r.log_prob, value=r.value, advantage=advantage,
                  target=target)
    batch = jax.tree.map(lambda x: jnp.reshape(x, (-1,) + x.shape[2:]), batch)
    params, opt, logs = ppo_update({"actor": ms.actor, "critic": ms.critic}, ms.opt, batch,
                                   jax.random.split(key, lc.update_epochs), nets, tx, lc)
    ms = ms.replace(actor=params["actor"], critic=params["critic"], opt=opt,
                    updates=ms.updates + lc.update_epochs * lc.num_minibatches,
                    rollout=r.replace(count=jnp.zeros((), jnp.int32)))
    return ms, {**{k: jnp.mean(logs[k]) for k in _PPO_LOGS}, "updated": jnp.float32(1)}


def make_ppo_selector(config: Any, obs_dim: int, num_workers: int) -> Manager:
    """The HPPO manager: a categorical policy over `num_workers` workers, trained by PPO;
    `config` a `SelectConfig` whose `learner` is a `PPOLearnerConfig`.

    `propose` samples the worker, `act` takes the most probable one. `learn` appends the
    segment's decisions of the `num_envs` envs to the rollout and, once it holds
    `num_steps` of them, runs GAE over the decisions (`gamma`, `gae_lambda`; a `done`
    segment stops the recursion, a `terminal` one also the bootstrap) and PPO's update
    (`ppo_update`: `update_epochs` shuffled epochs of `num_minibatches` clipped-surrogate
    steps) under `lax.cond`, then empties the rollout.

    The log-probabilities and values are computed in `learn` from the segment's observation
    and index: the parameters change only in the update that empties the rollout, so they are
    exactly those that chose (`propose`) every decision the rollout holds. Observations are
    not normalised. Logs `manager_policy_loss`, `manager_value_loss`, `manager_entropy`,
    `manager_approx_kl`, `manager_clip_fraction` (NaN on calls without an update) and
    `manager_updated` (1 on calls that updated).
    """
    lc, batch_envs = config.learner, config.num_envs
    nets = _selector_networks(config, num_workers)
    n = lc.num_steps
    iterations = max(config.total_steps // (config.num_envs * config.segment_steps * n), 1)
    tx = ppo_optimizer(lc, iterations)

    def init(key: jax.Array) -> PPOSelectorState:
        k_actor, k_critic = jax.random.split(key)
        dummy = jnp.zeros((1, obs_dim))
        actor, critic = nets.actor.init(k_actor, dummy), nets.critic.init(k_critic, dummy)
        return PPOSelectorState(actor=actor, critic=critic, opt=tx.init({"actor": actor, "critic": critic}),
                                rollout=_empty_rollout(n, batch_envs, obs_dim), updates=jnp.zeros((), jnp.int32))

    def choose(ms: PPOSelectorState, obs: jax.Array, key: jax.Array | None) -> jax.Array:
        logits = nets.actor.apply(ms.actor, obs)
        index = jnp.argmax(logits, axis=-1) if key is None else jax.random.categorical(key, logits)
        return selection(index.astype(jnp.int32))

    def update(ms: PPOSelectorState, key: jax.Array):
        return _rollout_update(ms, key, nets, tx, lc)

    def skip(ms: PPOSelectorState, key: jax.Array):
        return ms, {**{k: jnp.float32(jnp.nan) for k in _PPO_LOGS}, "updated": jnp.float32(0)}

    def learn(ms: PPOSelectorState, seg: Segment, worker: WorkerView, key: jax.Array, steps: jax.Array):
        if seg.obs.shape[0] != batch_envs:
            raise ValueError(f"segment has {seg.obs.shape[0]} envs but the PPO selector was made for "
                             f"num_envs={batch_envs}")
        index = jnp.clip(selected(seg.goal), 0, num_workers - 1)
        log_prob, _ = log_prob_entropy(nets, ms.actor, seg.obs, index)
        r = _append(ms.rollout, seg, index, log_prob, nets.critic.apply(ms.critic, seg.obs))
        # every seed fills its rollout on the same schedule: agreeing over the seed axis keeps
        # the update a real branch under the trainers' seed vmap (hrljax.batching)
        ms, logs = jax.lax.cond(seed_schedule(r.count >= n), update, skip, ms.replace(rollout=r), key)
        return ms, {f"manager_{k}": v for k, v in logs.items()}

    return Manager(init=init, propose=lambda ms, obs, key, steps: choose(ms, obs, key),
                   act=lambda ms, obs, key: choose(ms, obs, None), learn=learn, learns=True,
                   heads=Heads(output=lambda ms, obs: nets.actor.apply(ms.actor, obs), discrete=True))
