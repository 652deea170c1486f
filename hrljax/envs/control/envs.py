"""The direct-control environments: a first- or second-order plant, a scenario, a reward.

Source: "Application of deep reinforcement learning for control problems", NTNU 2019, §3.1 and
Table 3.1. One control step of `dt` seconds, `u` float32 [1] ∈ [−10, 10] (a DDPG agent acting
in [−1, 1] is scaled by `hrljax.envs.base.to_env_action`):

1. the commanded input `u` passes the dead-time delay line (`dead_time` [s], 0 by default);
2. an input disturbance (scenario `input_disturbance`) adds to it once its time has come;
3. the plant integrates over `dt` with the input held (RK4, `.plants`);
4. the measurement `y_m = y + d_out + noise·N(0, 1)` (`d_out`: `output_disturbance` only);
5. `e = SP − y_m`; reward `−|e|` (eqs. 3.11–3.12) or, with `reward="squared_du"`,
   `−e² − w·Δu²` (eq. 4.1, `w = du_weight` = 0.01, `Δu` the change of the commanded u).

Observation float32 [3] `(y_m, ẏ, e)` (eq. 3.16), clipped to the box y ∈ [−50, 50],
ẏ ∈ [−20, 20], e ∈ [−100, 100]. No termination: with |u| ≤ 10 the plants of gain 3 stay within
|y| ≤ 30 (45 with the largest input disturbance), inside the box; episodes end by the time limit.

Scenarios (events drawn from the reset key; ranges are sweepable `State.params`):
`constant` setpoint `setpoint` from t = 0; `setpoint_change` 0 → ±U(setpoint_low,
setpoint_high) at t ~ U(event_time_low, event_time_high); `input_disturbance` /
`output_disturbance` setpoint 0, a step of ±U(disturbance_low, disturbance_high) from
t ~ U(event_time_low, event_time_high).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
from flax import struct

from hrljax.envs.base import Bounds, Env, State
from hrljax.envs.control import plants
from hrljax.validation import validate

ORDERS = ("first", "second")
SCENARIOS = ("constant", "setpoint_change", "input_disturbance", "output_disturbance")
REWARDS = ("abs", "squared_du")
OBS_LOW, OBS_HIGH = (-50.0, -20.0, -100.0), (50.0, 20.0, 100.0)
U_MAX = 10.0
"""Input limit |u| ≤ 10 (the study's u ∈ [−10, 10])."""


@dataclasses.dataclass(frozen=True)
class ControlConfig:
    """Construction-time settings (`hrljax.make("setpoint_change", dt=0.05, ...)`); the fields
    that are also `ControlParams` give the default sweepable values."""

    order: str = "second"
    """Plant: `"first"` K/(τs+1) or `"second"` K/(τ²s²+2ζτs+1)."""
    scenario: str = "setpoint_change"
    """One of `constant`, `setpoint_change`, `input_disturbance`, `output_disturbance`."""
    duration: float = 20.0
    """Episode length [s] (not printed by the study: 20 s holds the event and ≥ 10 s after it, over
    three times the hand-tuned loop's 2 % settling time)."""
    dt: float = 0.1
    """Control step [s] (not printed by the study: 1/20 of τ = 2 s, 1/125 of the open loop's
    natural period 4π s, so the sampled PID behaves as the continuous one)."""
    substeps: int = 1
    """RK4 steps per control step (1: RK4's local error is ~(Δt/τ)⁵ ≈ 3e-7 here)."""
    reward: str = "abs"
    """`"abs"`: −|e|; `"squared_du"`: −e² − du_weight·Δu² (eq. 4.1)."""
    du_weight: float = 0.01
    """w of the Δu² term (eq. 4.1)."""
    gain: float = 3.0
    """Plant gain K_p [y per u]."""
    tau: float = 2.0
    """Time constant τ_p (first order) or τ_s (second order) [s]."""
    zeta: float = 0.25
    """Damping ratio ζ (second order)."""
    dead_time: float = 0.0
    """Input dead time θ_p [s] (rounded to whole control steps, at most `max_dead_time`)."""
    max_dead_time: float = 2.0
    """Length of the delay line [s] (fixes the shapes; `dead_time` may be swept up to it)."""
    noise: float = 0.0
    """Std of Gaussian measurement noise on y [y units]."""
    setpoint: float = 5.0
    """Setpoint of the `constant` scenario [y units]."""
    setpoint_low: float = 2.0
    """Smallest |new setpoint| of `setpoint_change` [y units]."""
    setpoint_high: float = 10.0
    """Largest |new setpoint| (u = 10 holds y = 30 on K = 3; 10 leaves room to overshoot)."""
    event_time_low: float = 1.0
    """Earliest setpoint change or disturbance [s]."""
    event_time_high: float = 10.0
    """Latest one [s] (≥ 10 s of the 20 s episode left after it; at most `duration` unless the
    scenario is `constant`)."""
    disturbance_low: float = 1.0
    """Smallest |disturbance| [u units for input, y units for output]."""
    disturbance_high: float = 5.0
    """Largest |disturbance| (half the input range)."""

    def __post_init__(self):
        validate(self)  # types, finiteness and each field's range (hrljax.validation)
        for field, valid in (("order", ORDERS), ("scenario", SCENARIOS), ("reward", REWARDS)):
            if getattr(self, field) not in valid:
                raise ValueError(f"{field}={getattr(self, field)!r}: expected one of {', '.join(valid)}")
        for field in ("duration", "dt", "gain", "tau"):
            if not (math.isfinite(getattr(self, field)) and getattr(self, field) > 0):
                raise ValueError(f"{field} must be finite and > 0, got {getattr(self, field)!r}")
        if self.substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {self.substeps!r}")
        if not 0 <= self.dead_time <= self.max_dead_time:
            raise ValueError(f"dead_time must lie in [0, max_dead_time={self.max_dead_time}], got {self.dead_time!r}")
        if not self.duration >= self.dt:
            raise ValueError(f"duration must be >= dt={self.dt}, got {self.duration!r}")
        events_fit = self.event_time_high <= self.duration or self.scenario == "constant"
        if not (0 <= self.event_time_low <= self.event_time_high and events_fit):
            raise ValueError("event times need 0 <= event_time_low <= event_time_high <= duration, got "
                             f"{self.event_time_low!r}, {self.event_time_high!r}")


@struct.dataclass
class ControlParams:
    """Sweepable parameters (float32 [] leaves; changing them does not recompile)."""

    gain: jax.Array
    tau: jax.Array
    zeta: jax.Array
    dead_time: jax.Array
    noise: jax.Array
    setpoint: jax.Array
    setpoint_low: jax.Array
    setpoint_high: jax.Array
    event_time_low: jax.Array
    event_time_high: jax.Array
    disturbance_low: jax.Array
    disturbance_high: jax.Array
    du_weight: jax.Array


@struct.dataclass
class ControlData:
    """Plant, delay line, clock and the episode's events (`State.data`)."""

    x: jax.Array
    """float32 [2] plant state ((y, ẏ) second order; (y, 0) first order)."""
    buffer: jax.Array
    """float32 [L + 1] delay line of commanded inputs, newest first."""
    t: jax.Array
    """int32 [] control steps since reset."""
    u_prev: jax.Array
    """float32 [] the previous commanded input (0 at reset), for Δu."""
    sp_before: jax.Array
    """float32 [] setpoint before the change."""
    sp_after: jax.Array
    """float32 [] setpoint from `sp_step` on."""
    sp_step: jax.Array
    """int32 [] step index of the setpoint change."""
    disturbance: jax.Array
    """float32 [] size of the disturbance (0: none)."""
    dist_step: jax.Array
    """int32 [] step index from which it acts."""
    rng: jax.Array
    """PRNG key of the measurement noise."""


def signed_uniform(key: jax.Array, low, high) -> jax.Array:
    """float32 [] `±U(low, high)` with a random sign."""
    k_sign, k_size = jax.random.split(key)
    sign = jnp.where(jax.random.bernoulli(k_sign), 1.0, -1.0)
    return sign * jax.random.uniform(k_size, (), jnp.float32, low, high)


class ControlEnv(Env):
    """Direct control of a plant (module docstring); also the inner loop of the tuning envs."""

    deterministic = True
    """The first observation does not depend on the reset key (x₀ = 0 at rest, as in the study);
    the key draws only the events that come later (read by the registry contract's tests)."""

    def __init__(self, config: ControlConfig = ControlConfig()):
        self.config = config
        self.delay_length = int(round(config.max_dead_time / config.dt))

    @property
    def observation_bounds(self) -> Bounds:
        """`(y, ẏ, e) ∈ [−50, 50] × [−20, 20] × [−100, 100]`."""
        return Bounds(low=list(OBS_LOW), high=list(OBS_HIGH))

    @property
    def action_bounds(self) -> Bounds:
        """`u ∈ [−10, 10]`."""
        return Bounds(low=[-U_MAX], high=[U_MAX])

    @property
    def episode_length(self) -> int:
        """`round(duration / dt)` control steps."""
        return int(round(self.config.duration / self.config.dt))

    @property
    def dt(self) -> float:
        """Control step [s]."""
        return self.config.dt

    def default_params(self) -> ControlParams:
        """The config's values as float32 [] leaves."""
        names = [f.name for f in dataclasses.fields(ControlParams)]
        return ControlParams(**{n: jnp.float32(getattr(self.config, n)) for n in names})

    def plant(self, params: ControlParams) -> plants.LinearPlant:
        """The plant of `params` (order from the config)."""
        if self.config.order == "first":
            return plants.first_order(params.gain, params.tau)
        return plants.second_order(params.gain, params.tau, params.zeta)

    def _events(self, key: jax.Array, p: ControlParams):
        """(sp_before, sp_after, sp_step, disturbance, dist_step) of a fresh episode."""
        k_size, k_time = jax.random.split(key)
        step = jnp.round(jax.random.uniform(k_time, (), jnp.float32, p.event_time_low, p.event_time_high)
                         / self.config.dt).astype(jnp.int32)
        zero, scenario = jnp.zeros((), jnp.float32), self.config.scenario
        if scenario == "constant":
            return p.setpoint, p.setpoint, jnp.zeros((), jnp.int32), zero, jnp.zeros((), jnp.int32)
        if scenario == "setpoint_change":
            return zero, signed_uniform(k_size, p.setpoint_low, p.setpoint_high), step, zero, step
        return zero, zero, step, signed_uniform(k_size, p.disturbance_low, p.disturbance_high), step

    def reset(self, key: jax.Array, params: ControlParams | None = None) -> State:
        """Plant at rest (x₀ = 0), events drawn from `key`; reward and done 0."""
        p = self._params(params)
        k_events, k_noise = jax.random.split(key)
        sp0, sp1, sp_step, dist, dist_step = self._events(k_events, p)
        data = ControlData(x=jnp.zeros(2, jnp.float32), buffer=jnp.zeros(self.delay_length + 1, jnp.float32),
                           t=jnp.zeros((), jnp.int32), u_prev=jnp.zeros((), jnp.float32), sp_before=sp0,
                           sp_after=sp1, sp_step=sp_step, disturbance=dist, dist_step=dist_step, rng=k_noise)
        data, obs, y, e, sp = self._observe(data, p, jnp.zeros((), jnp.float32))
        zero = jnp.zeros((), jnp.float32)
        return State(data=data, obs=obs, reward=zero, done=zero, params=p,
                     metrics={"y": y, "u": zero, "setpoint": sp, "error": e})

    def _observe(self, data: ControlData, p: ControlParams, u_applied: jax.Array):
        """(data with the noise key advanced, obs [3], measured y, error e, setpoint) at `data.t`."""
        rng, k = jax.random.split(data.rng)
        plant = self.plant(p)
        after = data.t >= data.dist_step
        d_out = jnp.where(after & (self.config.scenario == "output_disturbance"), data.disturbance, 0.0)
        y = plants.output(plant, data.x) + d_out + p.noise * jax.random.normal(k, (), jnp.float32)
        setpoint = jnp.where(data.t >= data.sp_step, data.sp_after, data.sp_before)
        e = setpoint - y
        rate = plants.output_rate(plant, data.x, u_applied)
        obs = jnp.clip(jnp.stack([y, rate, e]), jnp.array(OBS_LOW), jnp.array(OBS_HIGH)).astype(jnp.float32)
        return data.replace(rng=rng), obs, y, e, setpoint

    def step(self, state: State, action: jax.Array) -> State:
        """One control step with commanded input `action` float32 [1] (clipped to ±10)."""
        u = jnp.clip(jnp.reshape(jnp.asarray(action, jnp.float32), (-1,))[0], -U_MAX, U_MAX)
        return self.advance(state, u)

    def advance(self, state: State, u: jax.Array) -> State:
        """The step for a commanded input `u` float32 [] already inside the limits."""
        d, p = state.data, state.params
        delay = jnp.round(p.dead_time / self.config.dt).astype(jnp.int32)
        buffer, applied = plants.delay_push(d.buffer, u, delay)
        if self.config.scenario == "input_disturbance":
            applied = applied + jnp.where(d.t >= d.dist_step, d.disturbance, 0.0)
        x = plants.rk4_step(self.plant(p), d.x, applied, self.config.dt, self.config.substeps)
        data = d.replace(x=x, buffer=buffer, t=d.t + 1, u_prev=u)
        data, obs, y, e, sp = self._observe(data, p, applied)
        if self.config.reward == "abs":
            reward = -jnp.abs(e)
        else:
            reward = -(e**2) - p.du_weight * (u - d.u_prev) ** 2
        return state.replace(data=data, obs=obs, reward=reward.astype(jnp.float32), done=jnp.zeros((), jnp.float32),
                             metrics={"y": y, "u": u, "setpoint": sp, "error": e})
