"""The discrete PID law (positional form), pure JAX: output limits, an integral clamp (windup
guard) and an optional derivative on the measurement.

It lives with the control environments because three of them (`pid_tuning`, `online_tuning`,
`output_adjustment`) run it as their inner controller; `hrljax.control.pid` re-exports it
and adds the policy form and the named gain sets. One control step, error `e = SP − y`:

1. `I ← clip(I + e·Δt, −I_max, I_max)` (the windup guard clamps the integral itself);
2. `D = (e − e_prev)/Δt`, or `−(y − y_prev)/Δt` with `derivative_on_measurement` (no
   derivative kick when the setpoint jumps);
3. `u = clip(K_p·e + K_i·I + K_d·D, u_min, u_max)`.

The study's PID (NTNU 2019, §3.2) is this with Δt the env's control step and `u ∈ [−10, 10]`.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
from flax import struct


@dataclasses.dataclass(frozen=True)
class PIDConfig:
    """Fixed settings of a PID (constants of the compiled program)."""

    dt: float = 0.1
    """Control step Δt [s] (the environments' `dt`)."""
    u_min: float = -10.0
    """Lower output limit [input units] (the study's u ∈ [−10, 10])."""
    u_max: float = 10.0
    """Upper output limit [input units]."""
    integral_limit: float = 20.0
    """Windup guard: |I| ≤ this [error units·s]. With K_i = 0.4 it caps the integral action at
    8, enough to hold a setpoint of 24 on a plant of gain 3."""
    derivative_on_measurement: bool = False
    """Differentiate −y instead of e (no kick at a setpoint step). False: on the error, the
    textbook form the study's PID uses."""

    def __post_init__(self):
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"PIDConfig.dt must be finite and > 0 [s], got {self.dt!r}")
        if not self.u_max > self.u_min:
            raise ValueError(f"PIDConfig needs u_max > u_min, got u_min={self.u_min!r}, u_max={self.u_max!r}")
        if not self.integral_limit >= 0:
            raise ValueError(f"PIDConfig.integral_limit must be >= 0, got {self.integral_limit!r}")


@struct.dataclass
class PIDState:
    """What a PID remembers between steps (float32 [] each, or [B] batched)."""

    integral: jax.Array
    """I: the clamped integral of the error [error units·s]."""
    prev_error: jax.Array
    """e of the previous step (the first step's derivative uses the value given to `pid_init`)."""
    prev_measurement: jax.Array
    """y of the previous step."""


def pid_init(error=0.0, measurement=0.0) -> PIDState:
    """A PID at rest whose 'previous' error and measurement are the given ones (pass the first
    step's to avoid a derivative kick at t = 0)."""
    error = jnp.asarray(error, jnp.float32)
    return PIDState(integral=jnp.zeros_like(error), prev_error=error,
                    prev_measurement=jnp.asarray(measurement, jnp.float32) + jnp.zeros_like(error))


def pid_step(config: PIDConfig, state: PIDState, gains: jax.Array, error: jax.Array,
             measurement: jax.Array) -> tuple[PIDState, jax.Array]:
    """One PID step: `(state', u)` for `gains` float32 [..., 3] `(K_p, K_i, K_d)`, `error`
    e and `measurement` y (float32 [...]); `u` float32 [...] inside the output limits."""
    gains = jnp.asarray(gains, jnp.float32)
    kp, ki, kd = gains[..., 0], gains[..., 1], gains[..., 2]
    integral = jnp.clip(state.integral + error * config.dt, -config.integral_limit, config.integral_limit)
    if config.derivative_on_measurement:
        d = -(measurement - state.prev_measurement) / config.dt
    else:
        d = (error - state.prev_error) / config.dt
    u = jnp.clip(kp * error + ki * integral + kd * d, config.u_min, config.u_max)
    return PIDState(integral=integral, prev_error=jnp.asarray(error, jnp.float32),
                    prev_measurement=jnp.asarray(measurement, jnp.float32)), u
