"""The environments with a PID inside: one-step tuning, online tuning, output adjustment.

Source: "Application of deep reinforcement learning for control problems", NTNU 2019, §3.3
(eqs. 3.17–3.23). Each runs a `ControlEnv` (by default the
`setpoint_change` scenario on the second-order plant) under the PID of `.pid`:

* `PidTuning` — a one-step episode: the action `(K_p, K_i, K_d)` ∈ [0, 10]³ runs the whole
  scenario under that PID; observation `[Σ|e|]` (0 at reset), reward the scenario's summed reward
  (`−Σ|e|` with the default reward), then `done`;
* `OnlineTuning` — every step the action `ΔK` ∈ [−5, 5]³ moves the gains (clipped to
  [0, 10]), the PID acts with them; observation `(K_p, K_i, K_d, y, ẏ, e)`; the gains start at
  `initial_gains` (0, 0, 0: the agent builds them from nothing, the study prints no start);
* `OutputAdjustment` — `u = clip(u_PID + a, ±10)` with `u_PID` and the agent's `a`
  each limited to [−10, 10]; the PID runs the `pid_gains` (the study's hand-tuned 6.4, 0.4, 3.8).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from hrljax.envs.base import Bounds, Env, State
from hrljax.envs.control.envs import OBS_HIGH, OBS_LOW, U_MAX, ControlConfig, ControlEnv
from hrljax.envs.control.pid import PIDConfig, PIDState, pid_init, pid_step

HAND_GAINS = (6.4, 0.4, 3.8)
"""The study's hand-tuned (K_p, K_i, K_d) after Ziegler–Nichols (eq. 3.10)."""
GAIN_MAX = 10.0
"""Gains live in [0, 10] (eqs. 3.17, 3.23)."""
DELTA_MAX = 5.0
"""Online tuning's |ΔK| ≤ 5 per step."""


@dataclasses.dataclass(frozen=True)
class TuningConfig(ControlConfig):
    """The inner scenario's settings plus the PID's."""

    integral_limit: float = 20.0
    """The PID's windup guard |I| ≤ this [error units·s] (`PIDConfig`)."""
    derivative_on_measurement: bool = False
    """The PID differentiates −y instead of e."""
    pid_gains: tuple[float, ...] = HAND_GAINS
    """(K_p, K_i, K_d) of `output_adjustment`'s PID (the study's hand-tuned gains)."""
    initial_gains: tuple[float, ...] = (0.0, 0.0, 0.0)
    """Gains at the start of an `online_tuning` episode."""

    def __post_init__(self):
        super().__post_init__()
        for field in ("pid_gains", "initial_gains"):
            gains = getattr(self, field)
            if len(gains) != 3 or not all(0 <= g <= GAIN_MAX for g in gains):
                raise ValueError(f"{field}={gains!r}: expected 3 gains in [0, {GAIN_MAX}]")


def pid_config(config: TuningConfig | ControlConfig) -> PIDConfig:
    """The PID an env of `config` runs (its dt, u ∈ [−10, 10], its windup guard)."""
    return PIDConfig(dt=config.dt, u_min=-U_MAX, u_max=U_MAX,
                     integral_limit=getattr(config, "integral_limit", 20.0),
                     derivative_on_measurement=getattr(config, "derivative_on_measurement", False))


def pid_start(state: State) -> PIDState:
    """A PID at rest for `state` of a `ControlEnv` (its 'previous' error and measurement
    are the first ones, so t = 0 has no derivative kick)."""
    return pid_init(state.obs[2], state.obs[0])


def pid_rollout(env: ControlEnv, config: PIDConfig, state: State, gains: jax.Array,
                steps: int | None = None) -> tuple[State, dict]:
    """Runs `env` from `state` for `steps` (default the episode) under the PID with `gains`
    float32 [3]; returns the final state and per-step traces float32 [steps]: `reward`, `y`,
    `u`, `setpoint`, `error`. Differentiable in `gains` (gradient tuning)."""

    def body(carry, _):
        s, ps = carry
        ps, u = pid_step(config, ps, gains, s.obs[2], s.obs[0])
        s = env.advance(s, u)
        return (s, ps), {"reward": s.reward, **s.metrics}

    (state, _), traces = jax.lax.scan(body, (state, pid_start(state)), None,
                                      length=env.episode_length if steps is None else steps)
    return state, traces


class _WithInner(Env):
    """Shares the inner scenario, its params and its PID."""

    deterministic = True
    """As `ControlEnv.deterministic`: the first observation does not depend on the key."""

    def __init__(self, config: TuningConfig = TuningConfig()):
        self.config = config
        self.inner = ControlEnv(config)
        self.pid = pid_config(config)

    @property
    def episode_length(self) -> int:
        """The inner scenario's."""
        return self.inner.episode_length

    @property
    def dt(self) -> float:
        """Control step [s]."""
        return self.config.dt

    def default_params(self):
        """The inner scenario's `ControlParams`."""
        return self.inner.default_params()


@struct.dataclass
class TuningData:
    """The inner scenario's state, the PID's memory and (online tuning) the gains."""

    inner: State
    pid: PIDState
    gains: jax.Array
    """float32 [3] the gains in force."""


class PidTuning(_WithInner):
    """One-step PID tuning (module docstring); `episode_length` 1."""

    @property
    def observation_bounds(self) -> Bounds:
        """`Σ|e| ∈ [0, 10⁵]`."""
        return Bounds(low=[0.0], high=[1e5])

    @property
    def action_bounds(self) -> Bounds:
        """`(K_p, K_i, K_d) ∈ [0, 10]³`."""
        return Bounds(low=[0.0] * 3, high=[GAIN_MAX] * 3)

    @property
    def episode_length(self) -> int:
        """One step."""
        return 1

    def reset(self, key: jax.Array, params=None) -> State:
        """The scenario drawn from `key`; observation `[0]`."""
        inner = self.inner.reset(key, self._params(params))
        zero = jnp.zeros((), jnp.float32)
        data = TuningData(inner=inner, pid=pid_start(inner), gains=jnp.zeros(3, jnp.float32))
        return State(data=data, obs=jnp.zeros(1, jnp.float32), reward=zero, done=zero, params=inner.params,
                     metrics={"sum_abs_error": zero})

    def step(self, state: State, action: jax.Array) -> State:
        """The whole scenario under the PID with gains `clip(action, 0, 10)`; then done."""
        gains = jnp.clip(jnp.asarray(action, jnp.float32), 0.0, GAIN_MAX)
        inner = state.data.inner.replace(params=state.params)
        final, traces = pid_rollout(self.inner, self.pid, inner, gains)
        total = jnp.sum(jnp.abs(traces["error"]))
        return state.replace(data=TuningData(inner=final, pid=state.data.pid, gains=gains),
                             obs=jnp.clip(total, 0.0, 1e5)[None], reward=jnp.sum(traces["reward"]),
                             done=jnp.ones((), jnp.float32), metrics={"sum_abs_error": total})


class OnlineTuning(_WithInner):
    """Online PID tuning (module docstring)."""

    @property
    def observation_bounds(self) -> Bounds:
        """`(K_p, K_i, K_d) ∈ [0, 10]³` then the scenario's `(y, ẏ, e)` box."""
        return Bounds(low=[0.0] * 3 + list(OBS_LOW), high=[GAIN_MAX] * 3 + list(OBS_HIGH))

    @property
    def action_bounds(self) -> Bounds:
        """`ΔK ∈ [−5, 5]³`."""
        return Bounds(low=[-DELTA_MAX] * 3, high=[DELTA_MAX] * 3)

    def reset(self, key: jax.Array, params=None) -> State:
        """The scenario from `key`, gains `initial_gains`."""
        inner = self.inner.reset(key, self._params(params))
        gains = jnp.asarray(self.config.initial_gains, jnp.float32)
        data = TuningData(inner=inner, pid=pid_start(inner), gains=gains)
        return State(data=data, obs=jnp.concatenate([gains, inner.obs]), reward=inner.reward, done=inner.done,
                     params=inner.params, metrics=inner.metrics)

    def step(self, state: State, action: jax.Array) -> State:
        """Gains += clip(action, ±5), clipped to [0, 10]; one PID step of the scenario."""
        d = state.data
        delta = jnp.clip(jnp.asarray(action, jnp.float32), -DELTA_MAX, DELTA_MAX)
        gains = jnp.clip(d.gains + delta, 0.0, GAIN_MAX)
        inner = d.inner.replace(params=state.params)
        pid, u = pid_step(self.pid, d.pid, gains, inner.obs[2], inner.obs[0])
        inner = self.inner.advance(inner, u)
        return state.replace(data=TuningData(inner=inner, pid=pid, gains=gains),
                             obs=jnp.concatenate([gains, inner.obs]), reward=inner.reward, done=inner.done,
                             metrics=inner.metrics)


class OutputAdjustment(_WithInner):
    """The agent's output added to the PID's (module docstring)."""

    @property
    def observation_bounds(self) -> Bounds:
        """The scenario's `(y, ẏ, e)` box."""
        return self.inner.observation_bounds

    @property
    def action_bounds(self) -> Bounds:
        """The agent's share `a ∈ [−10, 10]`."""
        return Bounds(low=[-U_MAX], high=[U_MAX])

    def reset(self, key: jax.Array, params=None) -> State:
        """The scenario from `key`; the PID at rest."""
        inner = self.inner.reset(key, self._params(params))
        data = TuningData(inner=inner, pid=pid_start(inner), gains=jnp.asarray(self.config.pid_gains, jnp.float32))
        return State(data=data, obs=inner.obs, reward=inner.reward, done=inner.done, params=inner.params,
                     metrics={**inner.metrics, "u_agent": jnp.zeros((), jnp.float32)})

    def step(self, state: State, action: jax.Array) -> State:
        """`u = clip(u_PID + clip(a, ±10), ±10)`, one step of the scenario."""
        d = state.data
        a = jnp.clip(jnp.reshape(jnp.asarray(action, jnp.float32), (-1,))[0], -U_MAX, U_MAX)
        inner = d.inner.replace(params=state.params)
        pid, u_pid = pid_step(self.pid, d.pid, d.gains, inner.obs[2], inner.obs[0])
        inner = self.inner.advance(inner, jnp.clip(u_pid + a, -U_MAX, U_MAX))
        return state.replace(data=d.replace(inner=inner, pid=pid), obs=inner.obs, reward=inner.reward,
                             done=inner.done, metrics={**inner.metrics, "u_agent": a})
