"""The one interface every agent's `make_train(config, env)` returns.

A run's whole state is one pytree (the agent's `*State` dataclass). The host loop
(`hrljax.runner.train`) only calls `init` once and `chunk` repeatedly — logging, checkpointing
and drawing progress between chunks — so a run can stop and resume at any chunk boundary;
`train` is the same run as one program (`jax.vmap(trainer.train, axis_name=hrljax.batching.SEED_AXIS)`
trains several seeds; the name keeps rare branches branches, see `hrljax.batching`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax


class Trainer(NamedTuple):
    """Compiled-to-be pieces of one training run."""

    init: Callable[[jax.Array], Any]
    """`init(key) -> state`: parameters, optimisers, buffers, env state, counters."""
    chunk: Callable[[Any], tuple[Any, dict]]
    """`chunk(state) -> (state, metrics)`: `config.chunk_steps` env steps plus their updates;
    metrics are float32 [] scalars (`episode_return`, `steps`, losses, …)."""
    train: Callable[[jax.Array], tuple[Any, dict]]
    """`train(key) -> (state, metrics)`: `init` then `num_chunks` chunks in one scan; each
    metric gets a leading [num_chunks] axis."""
    act: Callable[[Any, jax.Array], jax.Array]
    """`act(state, obs [..., obs_dim]) -> env action`: the deterministic (greedy) policy."""
    num_chunks: int
    """Chunks in the full run (`ceil(total_steps / chunk_steps)`)."""
    networks: Any = None
    """The agent's flax modules, for inspection and tests."""
    evaluate: Callable[..., Any] | None = None
    """`evaluate(state, key, num_episodes, env_params=None, observe=…) ->`
    `EvalResult` for agents whose policy is not a function
    of the observation alone (hierarchies, `hrljax.agents.hrl.rollout.make_evaluate`);
    None: evaluate `act` with `hrljax.agents.common.acting.evaluate`."""
    heads: Any = None
    """`hrljax.attacks.Heads` over the state, what a gradient attack differentiates: the
    actor and critic (DDPG, TD3), the policy's mean or logits (PPO), the Q-values (DQN); None
    where there is none (tabular Q-learning; hierarchies carry theirs per level in `levels`)."""
    levels: Any = None
    """A hierarchy's `Levels` (its manager and worker
    functions); None for flat agents."""
