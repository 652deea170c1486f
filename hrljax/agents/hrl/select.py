"""Manager–worker *selection* (HDDPG, HPPO; docs/studies/orchard.md, the orchard study) and rule switching (docs/studies/panda.md).

A selector does not set goals: every decision it picks which of K frozen, pre-trained workers
acts, and the chosen worker's action is executed until the next decision (`segment_steps`
env steps later, 1 by default: a decision every step). The choice travels through the generic
hierarchical rollout (`hrljax.agents.hrl.rollout`) as a float32 [B, 1] "goal" holding the
worker index (`selection`).

* `ensemble_worker` turns K `FrozenWorker` policies into one rollout
  `Worker`: the selected worker drives its own action
  dimensions, every other dimension gets the normalised action 0 (the centre of the env's box).
* `make_ddpg_selector` (HDDPG): a DDPG manager with one output `u ∈ [−1, 1]`; the
  interval is cut into K consecutive ranges and range k executes worker k
  (`select_from_output`). Range widths are proportional to the **preference factors**
  `p_k`: `width_k = 2 p_k / Σ_j p_j` (equal ranges when all `p_k = 1`). The orchard study only
  says "if in given action probability range: range k: execute worker_k" and names the workers
  by their "preferred task" (the task each was trained for); it gives no formula for the bias,
  so proportional widths are this module's reading of the orchard study's "preference factors can bias
  it towards a worker": with uniform `u` (warm-up) worker k runs with probability
  `p_k / Σ p`, and a wider range keeps more of the actor's noisy outputs.
* `make_ppo_selector` (HPPO): a PPO manager with a categorical over the K workers,
  on-policy over a rollout of its own last `num_segments` decisions; the preferences enter as
  a fixed prior on the logits, `log p_k / Σ p`, so the initial policy picks worker k with
  probability `p_k / Σ p` as the DDPG warm-up does.
* `rule_manager` / `threshold_rule`: a deterministic switch, e.g. the Panda hybrid
  controller's "`d_min < τ_hyb` → the avoiding worker, else the reaching one" (docs/studies/panda.md).

`make_select` builds the training run (a `Trainer`
over `make_segment`) and its greedy evaluator
(`make_evaluate`). Everything is pure JAX, safe under `jit`,
`vmap` and `lax.scan`.

Shapes: B = `num_envs`, K workers, `obs_dim` the env's observation size, `act_dim` its
action size, N = `num_segments` (PPO), c = `segment_steps`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from hrljax.agents.common.acting import to_env_action
from hrljax.agents.common.checks import check_fields
from hrljax.agents.common.gae import gae
from hrljax.agents.common.replay import ReplayBuffer, Transition, replay_add, replay_init, replay_sample
from hrljax.agents.common.trainer import Trainer
from hrljax.agents.ddpg.learner import LearnerState, attack_heads, make_learner
from hrljax.agents.hrl.protocol import Manager, Segment, WorkerView, no_learning, selected, selection
from hrljax.agents.hrl.rollout import HierarchyState, Worker, WorkerStep, make_trainer
from hrljax.agents.ppo.losses import Batch, ppo_loss
from hrljax.agents.ppo.networks import CategoricalActor, Networks, ValueCritic, log_prob_entropy
from hrljax.attacks import Heads
from hrljax.batching import seed_schedule
from hrljax.envs.base import Env
from hrljax.validation import validate

# ----------------------------------------------------------------------------------------------
# Frozen workers and the ensemble that executes the selected one


class FrozenWorker(NamedTuple):
    """One pre-trained worker whose parameters no longer change."""

    name: str
    """Label used in logs (`selected_<name>`); unique among a selector's workers."""
    policy: Callable[[jax.Array], jax.Array]
    """`policy(obs_slice [..., len(obs_index)]) -> action [..., len(action_index)]`, the
    worker's normalised action in [−1, 1]; a closure over fixed parameters."""
    obs_index: tuple[int, ...]
    """Indices of the env observation the worker sees, in the order its policy expects."""
    action_index: tuple[int, ...]
    """Indices of the env action vector the worker drives, in the order its policy outputs."""
    preference: float = 1.0
    """Preference factor p_k > 0 (relative width of its output range; module docstring)."""


def _check_workers(workers: Sequence[FrozenWorker], obs_dim: int | None = None,
                   act_dim: int | None = None) -> tuple[FrozenWorker, ...]:
    """`workers` as a tuple after checking names, indices and preferences."""
    workers = tuple(workers)
    if not workers:
        raise ValueError("workers must hold at least one FrozenWorker, got none")
    for w in workers:
        if not isinstance(w, FrozenWorker):
            raise ValueError(f"workers must be FrozenWorker tuples, got {w!r}")
    names = [w.name for w in workers]
    if len(set(names)) != len(names):
        raise ValueError(f"worker names must be unique, got {names!r}")
    for w in workers:
        for field, index, size in (("obs_index", w.obs_index, obs_dim),
                                   ("action_index", w.action_index, act_dim)):
            index = tuple(index)
            if field == "action_index" and not index:
                raise ValueError(f"worker {w.name!r}: action_index must name at least one action dim, got ()")
            if len(set(index)) != len(index):
                raise ValueError(f"worker {w.name!r}: {field} must not repeat an index, got {index!r}")
            if size is not None and any(not 0 <= int(i) < size for i in index):
                raise ValueError(f"worker {w.name!r}: {field} must lie in [0, {size}), got {index!r}")
    check_preferences(tuple(w.preference for w in workers))
    return workers


def worker_action(worker: FrozenWorker, obs: jax.Array, act_dim: int) -> jax.Array:
    """The normalised env action [..., act_dim] that `worker` alone produces from the env
    observation `obs` [..., obs_dim]: its clipped policy output in its `action_index` slots,
    0 elsewhere (what `ensemble_worker` executes when it is selected)."""
    out = jnp.asarray(worker.policy(obs[..., np.asarray(worker.obs_index, np.int32)]), jnp.float32)
    if out.shape[-1:] != (len(worker.action_index),):
        raise ValueError(f"worker {worker.name!r}: policy must return [..., {len(worker.action_index)}] "
                         f"(len(action_index)), got shape {out.shape}")
    full = jnp.zeros(obs.shape[:-1] + (act_dim,), jnp.float32)
    return full.at[..., np.asarray(worker.action_index)].set(jnp.clip(out, -1.0, 1.0))


def ensemble_worker(workers: Sequence[FrozenWorker], env: Env) -> Worker:
    """The rollout `Worker` that executes the selected worker.

    `act(wstate, obs [..., obs_dim], goal [..., 1])`: with `k = selected(goal)` (clipped to
    `[0, K − 1]`), the normalised action [..., act_dim] is 0 everywhere except
    `action[..., workers[k].action_index] = clip(workers[k].policy(obs[..., obs_index]), −1, 1)`.
    Every worker's policy is evaluated and the selected one kept (a `where`, which is what a
    per-env branch becomes under `vmap` anyway). `explore` is `act` (the workers are
    frozen), `learn` does nothing, `next_goal` is the identity (the choice holds for the
    segment) and `env_action` is `to_env_action`, so the
    unselected dims get the centre of the env's action box (0 for a symmetric box).
    """
    if env.discrete_actions:
        raise ValueError(f"ensemble_worker needs continuous actions; env {env.name!r} has discrete actions")
    obs_dim, act_dim = env.observation_size, env.action_size
    workers = _check_workers(workers, obs_dim, act_dim)

    def act(wstate: Any, obs: jax.Array, goal: jax.Array) -> jax.Array:
        index = jnp.clip(selected(goal), 0, len(workers) - 1)                    # [...]
        action = jnp.zeros(obs.shape[:-1] + (act_dim,), jnp.float32)
        for k, w in enumerate(workers):
            action = jnp.where((index == k)[..., None], worker_action(w, obs, act_dim), action)
        return action

    def explore(wstate: Any, obs: jax.Array, goal: jax.Array, key: jax.Array, steps: jax.Array) -> jax.Array:
        return act(wstate, obs, goal)

    def learn(wstate: Any, step: WorkerStep, key: jax.Array, steps: jax.Array):
        return wstate, {}

    return Worker(init=lambda key: (), explore=explore, act=act, learn=learn,
                  next_goal=lambda obs, goal, next_obs: goal,
                  env_action=lambda action: to_env_action(env, action))


# ----------------------------------------------------------------------------------------------
# Output ranges with preference factors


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


def resolve_preferences(preferences: Sequence[float] | None, workers: Sequence[FrozenWorker] | int):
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


# ----------------------------------------------------------------------------------------------
# Configuration


@dataclasses.dataclass(frozen=True)
class SelectConfig:
    """A selector run's hyperparameters. The DDPG manager's defaults are Spinning Up's DDPG
    (as `DDPGConfig`); the PPO manager's are CleanRL's discrete
    `ppo.py` (Huang et al. 2022). The orchard study gives no manager hyperparameters."""

    num_envs: int = 1
    """B: environments stepped in parallel (the orchard study trains on one)."""
    total_steps: int = 100_000
    """Env steps to train for, summed over the parallel envs."""
    chunk_steps: int = 1_000
    """Env steps per compiled chunk, a multiple of `num_envs * segment_steps`."""
    segment_steps: int = 1
    """c: env steps per manager decision (1: the manager picks a worker every step, as the orchard study's
    HDDPG algorithm does)."""
    manager: str = "ddpg"
    """`"ddpg"` (HDDPG: output ranges) or `"ppo"` (HPPO: a categorical over the workers)."""
    preferences: tuple[float, ...] | None = None
    """Preference factor per worker (> 0), overriding the workers' own `preference`; None uses
    theirs (default 1 each: equal ranges / a uniform prior)."""
    gamma: float = 0.99
    """Manager discount per decision."""
    actor_hidden: tuple[int, ...] | None = None
    """Manager actor (policy) hidden widths; None: (256, 256) for DDPG (Spinning Up), (64, 64)
    tanh for PPO (CleanRL)."""
    critic_hidden: tuple[int, ...] | None = None
    """Manager critic hidden widths; None as `actor_hidden`."""
    # -- DDPG manager
    learning_starts: int = 10_000
    """DDPG: env steps of uniform `u` before the actor chooses and updates begin (Spinning Up
    `start_steps`)."""
    batch_size: int = 100
    """DDPG: decisions per gradient update."""
    buffer_size: int = 1_000_000
    """DDPG: replay capacity [decisions], at least `num_envs`."""
    actor_lr: float = 1e-3
    """DDPG: Adam learning rate of the actor."""
    critic_lr: float = 1e-3
    """DDPG: Adam learning rate of the critic."""
    tau: float = 0.005
    """DDPG: Polyak rate of the target networks (Spinning Up polyak 0.995)."""
    exploration_noise: float = 0.1
    """DDPG: std of the Gaussian noise on `u` after warm-up [output units, `u ∈ [−1, 1]`]."""
    updates_per_segment: int = 1
    """DDPG: gradient updates after each decision (each segment)."""
    # -- PPO manager
    ppo_lr: float = 2.5e-4
    """PPO: Adam learning rate (CleanRL `ppo.py`; not annealed here)."""
    num_segments: int = 128
    """PPO: N, decisions per env in one on-policy rollout (CleanRL `num_steps`)."""
    update_epochs: int = 4
    """PPO: passes over each rollout."""
    num_minibatches: int = 4
    """PPO: minibatches per pass; must divide `num_segments * num_envs`."""
    clip_eps: float = 0.2
    """PPO: surrogate (and value) clip ε."""
    gae_lambda: float = 0.95
    """PPO: GAE λ over decisions."""
    vf_coef: float = 0.5
    """PPO: value-loss coefficient."""
    ent_coef: float = 0.01
    """PPO: entropy-bonus coefficient (CleanRL's discrete `ppo.py`)."""
    max_grad_norm: float = 0.5
    """PPO: global gradient-norm clip."""
    clip_value: bool = True
    """PPO: clip the value update around the collection-time value (CleanRL `clip_vloss`)."""
    normalise_advantage: bool = True
    """PPO: standardise advantages within each minibatch (CleanRL `norm_adv`)."""

    def __post_init__(self):
        validate(self)  # types, finiteness and each field's range (hrljax.validation)
        check_fields(
            self,
            positive=["num_envs", "total_steps", "chunk_steps", "segment_steps", "batch_size", "buffer_size",
                      "actor_lr", "critic_lr", "updates_per_segment", "ppo_lr", "num_segments",
                      "update_epochs", "num_minibatches", "clip_eps", "max_grad_norm"],
            unit=["gamma", "tau", "gae_lambda"],
            nonnegative=["learning_starts", "exploration_noise", "vf_coef", "ent_coef"],
            choices={"manager": ("ddpg", "ppo")},
        )
        for name in ("actor_hidden", "critic_hidden"):
            widths = getattr(self, name)
            if widths is not None and (not widths or any(int(w) < 1 for w in widths)):
                raise ValueError(f"{name} must be None or non-empty positive widths, got {widths!r}")
        if self.preferences is not None:
            check_preferences(self.preferences)
        if self.chunk_steps % self.steps_per_segment:
            raise ValueError(f"chunk_steps ({self.chunk_steps}) must be a multiple of "
                             f"num_envs * segment_steps ({self.steps_per_segment})")
        if self.buffer_size < self.num_envs:
            raise ValueError(f"buffer_size must be >= num_envs ({self.num_envs}), got {self.buffer_size}")
        if (self.num_segments * self.num_envs) % self.num_minibatches:
            raise ValueError(f"num_minibatches ({self.num_minibatches}) must divide num_segments * num_envs "
                             f"({self.num_segments * self.num_envs})")

    @property
    def steps_per_segment(self) -> int:
        """Env steps of one segment over all envs, `num_envs * segment_steps`."""
        return self.num_envs * self.segment_steps

    def hidden(self, which: str) -> tuple[int, ...]:
        """The resolved `actor_hidden` / `critic_hidden` of the configured manager."""
        widths = getattr(self, f"{which}_hidden")
        if widths is not None:
            return tuple(int(w) for w in widths)
        return (256, 256) if self.manager == "ddpg" else (64, 64)


# ----------------------------------------------------------------------------------------------
# HDDPG: a DDPG manager whose output range selects the worker


class _LearnerConfig(NamedTuple):
    """What `make_learner` reads: plain DDPG (one critic, no
    policy delay, no target smoothing)."""

    actor_hidden: tuple[int, ...]
    critic_hidden: tuple[int, ...]
    actor_lr: float
    critic_lr: float
    gamma: float
    tau: float
    twin_critics: bool = False
    policy_delay: int = 1
    target_noise: float = 0.0
    target_noise_clip: float = 0.5


@struct.dataclass
class DDPGSelectorState:
    """The HDDPG manager's networks and replay of decisions."""

    learner: LearnerState
    """Actor, critic, targets and optimiser states (act_dim 1: the output `u`)."""
    buffer: ReplayBuffer
    """Replay of `Transition`: obs float32 [obs_dim], action
    `u` float32 [1], segment reward float32 [], terminal float32 [], next_obs float32 [obs_dim]."""


def make_ddpg_selector(config: SelectConfig, obs_dim: int, workers: Sequence[FrozenWorker] | int) -> Manager:
    """The HDDPG manager over `workers` (or a count K): a DDPG actor `u = μ(obs) ∈ [−1, 1]`
    whose range (`select_from_output`) picks the worker.

    `propose`: `u ~ U(−1, 1)` while `steps < learning_starts`, else
    `clip(μ(obs) + N(0, exploration_noise²), −1, 1)`. `act`: `u = μ(obs)`.

    `learn` stores each env's decision `(obs, u, segment reward, next_obs, terminal)` and,
    from `learning_starts` on, makes `updates_per_segment` DDPG updates on replay batches.
    The `Segment` carries only the selected index k, not the
    `u` that chose it; since every `u` in range k executes the same worker, the stored `u`
    is drawn uniformly in range k — an equally true transition of the manager's MDP, which
    covers the whole range so the critic is fitted wherever the actor (and the bootstrap target
    `μ'(s')`) query it. Logs `manager_critic_loss`, `manager_actor_loss`, `manager_q`
    (NaN before learning starts).
    """
    prefs = resolve_preferences(config.preferences, workers)
    edges = jnp.asarray(range_edges(prefs))
    learner = make_learner(_LearnerConfig(config.hidden("actor"), config.hidden("critic"), config.actor_lr,
                                          config.critic_lr, config.gamma, config.tau), obs_dim, 1)

    def init(key: jax.Array) -> DDPGSelectorState:
        example = Transition(obs=jnp.zeros(obs_dim), action=jnp.zeros(1), reward=jnp.zeros(()),
                             terminal=jnp.zeros(()), next_obs=jnp.zeros(obs_dim))
        return DDPGSelectorState(learner=learner.init(key), buffer=replay_init(example, config.buffer_size))

    def act(ms: DDPGSelectorState, obs: jax.Array, key: jax.Array) -> jax.Array:
        return selection(select_from_output(learner.act(ms.learner, obs)[..., 0], prefs))

    def propose(ms: DDPGSelectorState, obs: jax.Array, key: jax.Array, steps: jax.Array) -> jax.Array:
        k_uniform, k_noise = jax.random.split(key)
        greedy = learner.act(ms.learner, obs)[..., 0]
        noise = config.exploration_noise * jax.random.normal(k_noise, greedy.shape)
        noisy = jnp.clip(greedy + noise, -1.0, 1.0)
        uniform = jax.random.uniform(k_uniform, greedy.shape, minval=-1.0, maxval=1.0)
        u = jnp.where(steps < config.learning_starts, uniform, noisy)
        return selection(select_from_output(u, prefs))

    def update(ms: DDPGSelectorState, key: jax.Array):
        k_batch, k_target = jax.random.split(key)
        ls, logs = learner.update(ms.learner, replay_sample(ms.buffer, k_batch, config.batch_size), k_target)
        return ms.replace(learner=ls), logs

    def learn(ms: DDPGSelectorState, seg: Segment, worker: WorkerView, key: jax.Array, steps: jax.Array):
        k_u, k_update = jax.random.split(key)
        index = jnp.clip(selected(seg.goal), 0, len(prefs) - 1)
        low, high = edges[index], edges[index + 1]
        u = low + jax.random.uniform(k_u, index.shape) * (high - low)
        ms = ms.replace(buffer=replay_add(ms.buffer, Transition(
            obs=seg.obs, action=u[:, None], reward=seg.reward, terminal=seg.terminal, next_obs=seg.next_obs)))

        def train(ms):
            ms, logs = jax.lax.scan(update, ms, jax.random.split(k_update, config.updates_per_segment))
            return ms, jax.tree.map(jnp.nanmean, logs)

        nan = jnp.float32(jnp.nan)
        ms, logs = jax.lax.cond(seed_schedule(steps >= config.learning_starts), train,
                                lambda ms: (ms, {"critic_loss": nan, "actor_loss": nan, "q": nan}), ms)
        return ms, {f"manager_{k}": v for k, v in logs.items()}

    return Manager(init=init, propose=propose, act=act, learn=learn, learns=True,
                   heads=attack_heads(learner, lambda ms: ms.learner))


# ----------------------------------------------------------------------------------------------
# HPPO: a PPO manager with a categorical over the workers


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
    """The PPO manager's on-policy rollout: its last decisions, time-major, N slots per env."""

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


def make_ppo_selector(config: SelectConfig, obs_dim: int, num_workers: int) -> Manager:
    """The HPPO manager: a categorical policy over `num_workers` workers, trained by PPO.

    `propose` samples the worker, `act` takes the most probable one. `learn` appends the
    segment's decisions of the `num_envs` envs to the rollout and, once it holds
    `num_segments` of them, runs GAE over the decisions (`gamma`, `gae_lambda`; a `done`
    segment stops the recursion, a `terminal` one also the bootstrap) and `update_epochs`
    shuffled epochs of `num_minibatches` clipped-surrogate updates
    (`ppo_loss`) under `lax.cond`, then empties the rollout.

    The log-probabilities and values are computed in `learn` from the segment's observation
    and index: the parameters change only in the update that empties the rollout, so they are
    exactly those that chose (`propose`) every decision the rollout holds. Observations are
    not normalised. Logs `manager_policy_loss`, `manager_value_loss`, `manager_entropy`,
    `manager_approx_kl`, `manager_clip_fraction` (NaN on calls without an update) and
    `manager_updated` (1 on calls that updated).
    """
    prefs = resolve_preferences(config.preferences, num_workers)
    total = sum(prefs)
    log_prior = tuple(math.log(p / total) for p in prefs)
    nets = Networks(actor=PreferenceCategorical(len(prefs), config.hidden("actor"), log_prior),
                    critic=ValueCritic(config.hidden("critic")), discrete=True, normalise_obs=False)
    tx = optax.chain(optax.clip_by_global_norm(config.max_grad_norm), optax.adam(config.ppo_lr, eps=1e-5))
    n, batch_envs = config.num_segments, config.num_envs
    batch_size = n * batch_envs
    minibatch = batch_size // config.num_minibatches

    def init(key: jax.Array) -> PPOSelectorState:
        k_actor, k_critic = jax.random.split(key)
        dummy = jnp.zeros((1, obs_dim))
        actor, critic = nets.actor.init(k_actor, dummy), nets.critic.init(k_critic, dummy)
        zeros = jnp.zeros((n, batch_envs))
        rollout = SegmentRollout(obs=jnp.zeros((n, batch_envs, obs_dim)), action=zeros.astype(jnp.int32),
                                 log_prob=zeros, value=zeros, reward=zeros, done=zeros, terminal=zeros,
                                 next_obs=jnp.zeros((n, batch_envs, obs_dim)), count=jnp.zeros((), jnp.int32))
        return PPOSelectorState(actor=actor, critic=critic, opt=tx.init({"actor": actor, "critic": critic}),
                                rollout=rollout, updates=jnp.zeros((), jnp.int32))

    def propose(ms: PPOSelectorState, obs: jax.Array, key: jax.Array, steps: jax.Array) -> jax.Array:
        return selection(jax.random.categorical(key, nets.actor.apply(ms.actor, obs)).astype(jnp.int32))

    def act(ms: PPOSelectorState, obs: jax.Array, key: jax.Array) -> jax.Array:
        return selection(jnp.argmax(nets.actor.apply(ms.actor, obs), axis=-1).astype(jnp.int32))

    def minibatch_update(ms: PPOSelectorState, batch: Batch):
        params = {"actor": ms.actor, "critic": ms.critic}
        (_, logs), grads = jax.value_and_grad(ppo_loss, has_aux=True)(
            params, batch, nets, config.clip_eps, config.vf_coef, config.ent_coef, config.clip_value,
            config.normalise_advantage)
        updates, opt = tx.update(grads, ms.opt, params)
        params = optax.apply_updates(params, updates)
        ms = ms.replace(actor=params["actor"], critic=params["critic"], opt=opt, updates=ms.updates + 1)
        return ms, logs

    def epoch(ms: PPOSelectorState, batch_and_key):
        batch, key = batch_and_key
        perm = jax.random.permutation(key, batch_size)
        shuffled = jax.tree.map(
            lambda x: jnp.reshape(x[perm], (config.num_minibatches, minibatch) + x.shape[1:]), batch)
        return jax.lax.scan(minibatch_update, ms, shuffled)

    def update(ms: PPOSelectorState, key: jax.Array):
        """GAE over the full rollout, then `update_epochs` epochs; empties the rollout."""
        r = ms.rollout
        next_value = nets.critic.apply(ms.critic, r.next_obs)
        advantage, target = gae(r.reward, r.value, next_value, r.terminal, r.done, config.gamma,
                                config.gae_lambda)
        batch = Batch(obs=r.obs, action=r.action, log_prob=r.log_prob, value=r.value, advantage=advantage,
                      target=target)
        batch = jax.tree.map(lambda x: jnp.reshape(x, (batch_size,) + x.shape[2:]), batch)
        keys = jax.random.split(key, config.update_epochs)
        ms, logs = jax.lax.scan(lambda ms, k: epoch(ms, (batch, k)), ms, keys)
        logs = {k: jnp.mean(logs[k]) for k in _PPO_LOGS}
        ms = ms.replace(rollout=r.replace(count=jnp.zeros((), jnp.int32)))
        return ms, {**logs, "updated": jnp.float32(1)}

    def skip(ms: PPOSelectorState, key: jax.Array):
        return ms, {**{k: jnp.float32(jnp.nan) for k in _PPO_LOGS}, "updated": jnp.float32(0)}

    def learn(ms: PPOSelectorState, seg: Segment, worker: WorkerView, key: jax.Array, steps: jax.Array):
        if seg.obs.shape[0] != batch_envs:
            raise ValueError(f"segment has {seg.obs.shape[0]} envs but the PPO selector was made for "
                             f"num_envs={batch_envs}")
        index = jnp.clip(selected(seg.goal), 0, len(prefs) - 1)
        log_prob, _ = log_prob_entropy(nets, ms.actor, seg.obs, index)
        r, i = ms.rollout, ms.rollout.count
        r = r.replace(obs=r.obs.at[i].set(seg.obs), action=r.action.at[i].set(index),
                      log_prob=r.log_prob.at[i].set(log_prob),
                      value=r.value.at[i].set(nets.critic.apply(ms.critic, seg.obs)),
                      reward=r.reward.at[i].set(seg.reward), done=r.done.at[i].set(seg.done),
                      terminal=r.terminal.at[i].set(seg.terminal),
                      next_obs=r.next_obs.at[i].set(seg.next_obs), count=i + 1)
        # every seed fills its rollout on the same schedule: agreeing over the seed axis keeps
        # the update a real branch under the trainers' seed vmap (hrljax.batching)
        ms, logs = jax.lax.cond(seed_schedule(r.count >= n), update, skip, ms.replace(rollout=r), key)
        return ms, {f"manager_{k}": v for k, v in logs.items()}

    return Manager(init=init, propose=propose, act=act, learn=learn, learns=True,
                   heads=Heads(output=lambda ms, obs: nets.actor.apply(ms.actor, obs), discrete=True))


# ----------------------------------------------------------------------------------------------
# Rule switching


def rule_manager(predicate: Callable[[jax.Array], jax.Array]) -> Manager:
    """A deterministic selector: `predicate(obs [B, obs_dim]) -> int32 [B]` worker index, the
    same in training (`propose`) and evaluation (`act`); no state, nothing learns."""

    def act(ms: Any, obs: jax.Array, key: jax.Array) -> jax.Array:
        return selection(jnp.asarray(predicate(obs), jnp.int32))

    return Manager(init=lambda key: (), propose=lambda ms, obs, key, steps: act(ms, obs, key), act=act,
                   learn=no_learning, learns=False)


def threshold_rule(feature: Callable[[jax.Array], jax.Array] | int, tau: float, below: int,
                   above: int) -> Callable[[jax.Array], jax.Array]:
    """The predicate `where(feature(obs) < tau, below, above)` int32 [B] for `rule_manager`.

    `feature` maps obs [B, obs_dim] to float32 [B] (e.g. the distance from the robot to the
    obstacle, d_min [m]); an int i means `obs[..., i]`. The Panda study's hybrid controller is
    `threshold_rule(d_min, τ_hyb, below=avoiding worker, above=reaching worker)`: strictly
    below τ it avoids, at or above τ it reaches.
    """
    for name, value in (("below", below), ("above", above)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
            raise ValueError(f"{name} must be a worker index (an int >= 0), got {value!r}")
    if not math.isfinite(float(tau)):
        raise ValueError(f"tau must be finite, got {tau!r}")
    column = feature if isinstance(feature, int | np.integer) else None

    def predicate(obs: jax.Array) -> jax.Array:
        value = obs[..., column] if column is not None else feature(obs)
        return jnp.where(jnp.asarray(value) < tau, int(below), int(above)).astype(jnp.int32)

    return predicate


# ----------------------------------------------------------------------------------------------
# The training run


class SelectRun(NamedTuple):
    """`make_select`'s result (unpacks as `trainer, evaluate`)."""

    trainer: Trainer
    """The run: `init`, `chunk`, `train`, `act`, `num_chunks`."""
    evaluate: Callable[..., Any]
    """`evaluate(hs, key, num_episodes, env_params=None, observe=…) -> EvalResult`: greedy
    episodes (`make_evaluate`)."""


def make_select(config: SelectConfig, env: Env, workers: Sequence[FrozenWorker],
                manager: Manager | None = None) -> SelectRun:
    """A selector run over the frozen `workers` on the bare `env` and its evaluator.

    The manager is `manager` when given (e.g. a `rule_manager`), else the one
    `config.manager` names, built with `config.preferences` or the workers' own. The state is
    a `HierarchyState`; `chunk` is a `lax.scan` of
    `chunk_steps / (num_envs · segment_steps)` segments (`make_segment`)
    and returns float32 [] metrics: `episode_return`, `episode_length`, `episodes` (of the
    episodes that ended in the chunk; NaN return when none did), `steps`, the manager's logs
    averaged over the chunk (NaN-skipping) and `selected_<name>`, the fraction of the chunk's
    decisions that picked each worker. `act(hs, obs)` is the greedy env action when
    `segment_steps == 1` (a decision every step; stochastic managers get a fixed key) and
    raises NotImplementedError otherwise (use `evaluate`, also `Trainer.evaluate`).
    """
    workers = _check_workers(workers, env.observation_size, env.action_size)
    worker = ensemble_worker(workers, env)
    if manager is None:
        config = dataclasses.replace(config, preferences=resolve_preferences(config.preferences, workers))
        manager = (make_ddpg_selector(config, env.observation_size, workers) if config.manager == "ddpg"
                   else make_ppo_selector(config, env.observation_size, len(workers)))
    c = config.segment_steps

    def shares(segs: Segment) -> dict:
        share = jnp.mean(jax.nn.one_hot(selected(segs.goal), len(workers)), axis=(0, 1))
        return {f"selected_{w.name}": share[k] for k, w in enumerate(workers)}

    def act(hs: HierarchyState, obs: jax.Array) -> jax.Array:
        if c != 1:
            raise NotImplementedError(f"act needs segment_steps == 1 (got {c}): with longer segments the "
                                      "choice depends on the decision step, so evaluate through "
                                      "make_select(...).evaluate")
        goal = manager.act(hs.manager, obs, jax.random.PRNGKey(0))
        return worker.env_action(worker.act(hs.worker, obs, goal))

    trainer = make_trainer(manager, worker, env, config.num_envs, c, 1, config.chunk_steps, config.total_steps,
                           act=act, segment_metrics=shares)
    evaluate = trainer.evaluate
    return SelectRun(trainer=trainer, evaluate=evaluate)


def make_select_train(config: SelectConfig, env: Env, workers: Sequence[FrozenWorker],
                      manager: Manager | None = None) -> Trainer:
    """The `Trainer` of `make_select` (its evaluator
    is `make_select(...).evaluate`)."""
    return make_select(config, env, workers, manager).trainer
