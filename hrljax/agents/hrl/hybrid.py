"""The hybrid controller of the Panda study (Algorithm 2): a rule-switching manager over two frozen
sub-controllers.

Each control step, with `d_T` the end-effector's distance to the target and `d_min` the
robot's minimum distance to the obstacle (both sensed by the env):

1. halt (all joint velocities 0) on a collision, `d_min < τ_o`, or at the goal, `d_T < τ_s`;
2. else, if `d_min < τ_hyb`, the **avoiding** sub-controller µ1 acts on the full state;
3. else the **reaching** sub-controller µ2 acts on its own (obstacle-free) part of the state.

Nothing is trained: the sub-controllers are DDPG runs on `panda_avoid` and `panda_reach`
(declared by `panda_reach_avoid`'s `workers`), loaded with
`load_workers`. The controller reads `d_min` and `d_T`
from `State.info` (the env's exact geometry), so it acts on the state, not on the observation:
see `hybrid_policy`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax
import jax.numpy as jnp

from hrljax.agents.hrl.select import FrozenWorker


@dataclasses.dataclass(frozen=True)
class HybridConfig:
    """The switch's thresholds (τ_o and τ_s are the env's: `PandaConfig`)."""

    tau_hyb: float = 0.2
    """τ_hyb [m]: the avoiding sub-controller acts while `d_min` is below this (must exceed τ_o)."""
    workers_dir: str = "runs"
    """Root of the run directories holding the trained sub-controllers."""


def switch(d_min: jax.Array, d_target: jax.Array, tau_o: float, tau_s: float,
           tau_hyb: float | jax.Array) -> jax.Array:
    """Algorithm 2's decision, int32 [...]: 0 halt, 1 avoid (µ1), 2 reach (µ2)."""
    act = jnp.where(d_min < tau_hyb, 1, 2)
    return jnp.where((d_min < tau_o) | (d_target < tau_s), 0, act).astype(jnp.int32)


def hybrid_action(obs: jax.Array, d_min: jax.Array, d_target: jax.Array, reach: FrozenWorker,
                  avoid: FrozenWorker, tau_o: float, tau_s: float, tau_hyb: float | jax.Array) -> tuple[jax.Array, jax.Array]:
    """One step of the hybrid controller on one env: `(action [7], mode [])` (see `switch`).

    `obs` [20] is `panda_reach_avoid`'s state; each sub-controller sees its `obs_index`.
    """
    mode = switch(d_min, d_target, tau_o, tau_s, tau_hyb)
    a_avoid = avoid.policy(obs[jnp.asarray(avoid.obs_index)])
    a_reach = reach.policy(obs[jnp.asarray(reach.obs_index)])
    action = jnp.where(mode == 1, a_avoid, a_reach)
    return jnp.where(mode == 0, jnp.zeros_like(action), action), mode


def hybrid_policy(env, workers: tuple[FrozenWorker, ...], tau_hyb: float | jax.Array) -> Callable:
    """`policy(state, key) -> action` for `hrljax.eval.episodes.episode_metrics` (`on_state`).

    Args:
      env: `panda_reach_avoid` (its config gives τ_o and τ_s).
      workers: `(reach, avoid)` as `load_workers` returns them.
      tau_hyb: the switching distance [m]; a traced float32 [] too (a sweep vmaps over it), in
        which case the check against τ_o is the caller's.
    """
    cfg = env.unwrapped.config
    if isinstance(tau_hyb, (int, float)) and not tau_hyb > cfg.tau_o:
        raise ValueError(f"tau_hyb={tau_hyb!r} must exceed the env's tau_o={cfg.tau_o!r}: below it the "
                         "controller halts before it could ever switch to avoiding")
    by_name = {w.name: w for w in workers}
    if set(by_name) != {"reach", "avoid"}:
        raise ValueError(f"the hybrid needs workers named 'reach' and 'avoid', got {sorted(by_name)}")

    def policy(state, key):
        del key  # deterministic
        action, _ = hybrid_action(state.obs, state.info["d_min"], state.info["d_target"], by_name["reach"],
                                  by_name["avoid"], cfg.tau_o, cfg.tau_s, tau_hyb)
        return action

    return policy
