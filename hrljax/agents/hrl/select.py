"""Manager–worker *selection* (HDDPG, HPPO; docs/studies/orchard.md, the orchard study) and rule switching (docs/studies/panda.md).

A selector does not set goals: every decision it picks which of K frozen, pre-trained workers
acts, and the chosen worker's action is executed until the next decision (`segment_steps`
env steps later, 1 by default: a decision every step). The choice travels through the generic
hierarchical rollout (`hrljax.agents.hrl.rollout`) as a float32 [B, 1] "goal" holding the
worker index (`selection`).

* `ensemble_worker` turns K `FrozenWorker` policies into one rollout
  `Worker`: the selected worker drives its own action
  dimensions, every other dimension gets the normalised action 0 (the centre of the env's box).
* `make_ddpg_selector` (HDDPG; `.selectors`, as the next): a DDPG manager with one output `u ∈ [−1, 1]`; the
  interval is cut into K consecutive ranges and range k executes worker k
  (`select_from_output`). Range widths are proportional to the **preference factors**
  `p_k`: `width_k = 2 p_k / Σ_j p_j` (equal ranges when all `p_k = 1`). The orchard study only
  says "if in given action probability range: range k: execute worker_k" and names the workers
  by their "preferred task" (the task each was trained for); it gives no formula for the bias,
  so proportional widths are this module's reading of the orchard study's "preference factors can bias
  it towards a worker": with uniform `u` (warm-up) worker k runs with probability
  `p_k / Σ p`, and a wider range keeps more of the actor's noisy outputs.
* `make_ppo_selector` (HPPO): a PPO manager with a categorical over the K workers,
  on-policy over a rollout of its own last `num_steps` decisions (PPO's one update, `hrljax.agents.ppo.update`); the preferences enter as
  a fixed prior on the logits, `log p_k / Σ p`, so the initial policy picks worker k with
  probability `p_k / Σ p` as the DDPG warm-up does.
* `rule_manager` / `threshold_rule`: a deterministic switch, e.g. the Panda hybrid
  controller's "`d_min < τ_hyb` → the avoiding worker, else the reaching one" (docs/studies/panda.md).

`make_select` builds the training run (a `Trainer`
over `make_segment`) and its greedy evaluator
(`make_evaluate`). Everything is pure JAX, safe under `jit`,
`vmap` and `lax.scan`.

Shapes: B = `num_envs`, K workers, `obs_dim` the env's observation size, `act_dim` its
action size, c = `segment_steps`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from hrljax.agents.common.acting import to_env_action
from hrljax.agents.common.checks import check_fields
from hrljax.agents.common.trainer import Trainer
from hrljax.agents.ddpg.train import DDPGLearnerConfig
from hrljax.agents.hrl.protocol import Manager, Segment, no_learning, selected, selection
from hrljax.agents.hrl.rollout import HierarchyState, Worker, WorkerStep, make_trainer
from hrljax.agents.hrl.selectors import (
    DDPGSelectorState,
    PPOSelectorState,
    PreferenceCategorical,
    SegmentRollout,
    check_preferences,
    make_ddpg_selector,
    make_ppo_selector,
    range_edges,
    resolve_preferences,
    select_from_output,
)
from hrljax.agents.ppo.train import PPOLearnerConfig
from hrljax.envs.base import Env
from hrljax.validation import validate

__all__ = ["HPPO_LEARNER", "DDPGSelectorState", "FrozenWorker", "PPOSelectorState", "PreferenceCategorical",
           "SegmentRollout", "SelectConfig", "SelectRun", "check_preferences", "ensemble_worker",
           "make_ddpg_selector", "make_ppo_selector", "make_select", "make_select_train", "range_edges",
           "resolve_preferences", "rule_manager", "select_from_output", "threshold_rule", "worker_action"]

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
# Configuration

HPPO_LEARNER = PPOLearnerConfig(lr=2.5e-4, anneal_lr=False, update_epochs=4, num_minibatches=4, ent_coef=0.01,
                                normalise_obs=False)
"""The HPPO manager's PPO settings: CleanRL's discrete `ppo.py` (Huang et al. 2022), its rate not
annealed, observations not normalised; `num_steps` 128 decisions per env per rollout."""


@dataclasses.dataclass(frozen=True)
class SelectConfig:
    """A selector run's hyperparameters: the run's own fields and the manager's learner config.

    The manager holds its agent's learner config, not the agent's whole config: the selector
    owns `num_envs`, `total_steps` and `chunk_steps`, so no manager flag exists only to be
    ignored. The learner's type is the manager's kind: a `DDPGLearnerConfig` makes HDDPG's
    output-range selector, a `PPOLearnerConfig` HPPO's categorical (`HDDPGConfig`,
    `HPPOConfig` fix one each; on the command line `--learner.batch-size 128`). In the learner,
    a "step" is a decision: `updates_per_step` (DDPG) counts updates per decision, `num_steps`
    (PPO) decisions per env in one rollout. The DDPG manager's defaults are Spinning Up's DDPG
    (`DDPGLearnerConfig`); the PPO manager's are `HPPO_LEARNER`. The orchard study gives no
    manager hyperparameters."""

    num_envs: int = 1
    """B: environments stepped in parallel (the orchard study trains on one)."""
    total_steps: int = 100_000
    """Env steps to train for, summed over the parallel envs."""
    chunk_steps: int = 1_000
    """Env steps per compiled chunk, a multiple of `num_envs * segment_steps`."""
    segment_steps: int = 1
    """c: env steps per manager decision (1: the manager picks a worker every step, as the orchard study's
    HDDPG algorithm does)."""
    preferences: tuple[float, ...] | None = None
    """Preference factor per worker (> 0), overriding the workers' own `preference`; None uses
    theirs (default 1 each: equal ranges / a uniform prior)."""
    learner: DDPGLearnerConfig | PPOLearnerConfig = DDPGLearnerConfig()
    """The manager's learner (its type is the kind: DDPG or PPO)."""

    def __post_init__(self):
        validate(self)  # types, finiteness and each field's range (hrljax.validation)
        check_fields(self, positive=["num_envs", "total_steps", "chunk_steps", "segment_steps"])
        if self.preferences is not None:
            check_preferences(self.preferences)
        if self.chunk_steps % self.steps_per_segment:
            raise ValueError(f"chunk_steps ({self.chunk_steps}) must be a multiple of "
                             f"num_envs * segment_steps ({self.steps_per_segment})")
        name, lc = type(self).__name__, self.learner
        if lc.normalise_obs:
            raise ValueError(f"{name}.learner.normalise_obs=True: a selector's manager sees raw observations; "
                             "expected False")
        if isinstance(lc, DDPGLearnerConfig):
            if lc.noise != "gaussian":
                raise ValueError(f"{name}.learner.noise={lc.noise!r}: HDDPG explores with Gaussian noise; "
                                 "expected 'gaussian'")
            if lc.buffer_size < self.num_envs:
                raise ValueError(f"{name}.learner.buffer_size must be >= num_envs ({self.num_envs}), "
                                 f"got {lc.buffer_size}")
        elif (lc.num_steps * self.num_envs) % lc.num_minibatches:
            raise ValueError(f"{name}.learner.num_minibatches ({lc.num_minibatches}) must divide "
                             f"learner.num_steps * num_envs ({lc.num_steps * self.num_envs})")

    @property
    def steps_per_segment(self) -> int:
        """Env steps of one segment over all envs, `num_envs * segment_steps`."""
        return self.num_envs * self.segment_steps

    @property
    def manager_kind(self) -> str:
        """`"ddpg"` or `"ppo"`: the kind of manager `learner`'s type makes."""
        return "ddpg" if isinstance(self.learner, DDPGLearnerConfig) else "ppo"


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
    `config.learner`'s type names (`SelectConfig.manager_kind`), built with `config.preferences` or the workers' own. The state is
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
        manager = (make_ddpg_selector(config, env.observation_size, workers) if config.manager_kind == "ddpg"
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
