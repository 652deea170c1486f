"""PID controllers as hrljax policies, and the study's named gain sets.

The PID law itself (`pid_step`, `PIDConfig`, `PIDState`) lives with the
control environments (`hrljax.envs.control.pid`), which run it inside `pid_tuning`,
`online_tuning` and `output_adjustment`; it is re-exported here. A PID has memory (the
integral, the previous error), while `hrljax.agents.common.acting.evaluate` runs a policy of
the observation alone, so `PIDObservation` carries that memory in the observation:
it appends `(I_prev, e_prev, y_prev)` — exactly the `PIDState` the PID would hold — and
`pid_policy` is then a pure function `(gains, obs) -> u`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from hrljax.envs.base import Bounds, State
from hrljax.envs.control.envs import ControlEnv
from hrljax.envs.control.pid import PIDConfig, PIDState, pid_init, pid_step
from hrljax.envs.control.tuning import HAND_GAINS, pid_config
from hrljax.envs.wrappers import Wrapper

__all__ = ["HAND_GAINS", "PIDConfig", "PIDObservation", "PIDState", "pid_init", "pid_policy", "pid_step"]


class PIDObservation(Wrapper):
    """A `ControlEnv` whose observation float32 [6] is
    `(y, ẏ, e, I_prev, e_prev, y_prev)`: the env's, then the PID memory before this step."""

    def __init__(self, env: ControlEnv, config: PIDConfig | None = None):
        super().__init__(env)
        self.pid = pid_config(env.unwrapped.config) if config is None else config

    @property
    def observation_bounds(self) -> Bounds:
        """The env's box, then `|I| ≤ integral_limit` and the env's e and y ranges."""
        b, lim = self.env.observation_bounds, self.pid.integral_limit
        return Bounds(low=list(b.low) + [-lim, b.low[2], b.low[0]], high=list(b.high) + [lim, b.high[2], b.high[0]])

    def _obs(self, obs: jax.Array, pid: PIDState) -> jax.Array:
        return jnp.concatenate([obs, jnp.stack([pid.integral, pid.prev_error, pid.prev_measurement])])

    def reset(self, key: jax.Array, params=None) -> State:
        state = self.env.reset(key, params)
        pid = pid_init(state.obs[2], state.obs[0])
        return state.replace(obs=self._obs(state.obs, pid))

    def step(self, state: State, action: jax.Array) -> State:
        memory = PIDState(*(state.obs[3:6]))
        pid, _ = pid_step(self.pid, memory, jnp.zeros(3), state.obs[2], state.obs[0])  # gains don't move memory
        state = self.env.step(state.replace(obs=state.obs[:3]), action)
        return state.replace(obs=self._obs(state.obs, pid))


def make_pid_policy(config: PIDConfig):
    """`policy(gains float32 [3], obs float32 [..., 6]) -> u float32 [..., 1]` reading a
    `PIDObservation`'s observation (batched over any leading axes)."""

    def policy(gains: jax.Array, obs: jax.Array) -> jax.Array:
        memory = PIDState(obs[..., 3], obs[..., 4], obs[..., 5])
        _, u = pid_step(config, memory, gains, obs[..., 2], obs[..., 0])
        return u[..., None]

    return policy


pid_policy = make_pid_policy(PIDConfig())
"""The policy of the default `PIDConfig` (Δt = 0.1 s, u ∈ [−10, 10], |I| ≤ 20)."""
