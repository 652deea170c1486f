"""Linear plants as state-space pytrees, integrated by a fixed-step RK4, with an input delay buffer.

The study's plants ("Application of deep reinforcement learning for control problems", NTNU 2019,
§3.1) are transfer functions; each becomes `ẋ = A x + B u`, `y = C x`:

* first order `K/(τ s + 1)`: `ẏ = (−y + K u)/τ` (the thesis's eq. 3.4 prints `B = −1/τ`, a sign
  slip against its eq. 3.1; the transfer function is taken as right);
* second order `K/(τ² s² + 2ζτ s + 1)` with state `(y, ẏ)`: `ÿ = (K u − 2ζτ ẏ − y)/τ²`;
* `n` equal first-order lags `K/(τ s + 1)ⁿ` (a plant with a finite ultimate gain in closed form,
  used to check the Ziegler–Nichols routine).

Every plant here has two or more states; the first order's second state has no dynamics (it stays
0), so the first- and second-order environments share one shape. The input is held constant over
a control step (zero-order hold) and integrated by `substeps` classic RK4 steps: written here
rather than taken from diffrax because a fixed-step linear RK4 is a few lines, is exactly
differentiable, and costs one fused loop under `jit`/`vmap`/`grad`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class LinearPlant:
    """`ẋ = A x + B u`, `y = C x` (pytree: sweeping K, τ, ζ changes values, not shapes)."""

    A: jax.Array
    """float32 [n, n] state matrix [1/s]."""
    B: jax.Array
    """float32 [n] input vector [state units per input unit per s]."""
    C: jax.Array
    """float32 [n] output row (y = C·x)."""


def first_order(gain, tau) -> LinearPlant:
    """`K/(τ s + 1)`: states `(y, 0)`; `gain` K [y per u], `tau` τ [s] (float [] each)."""
    gain, tau = jnp.asarray(gain, jnp.float32), jnp.asarray(tau, jnp.float32)
    zero = jnp.zeros((), jnp.float32)
    A = jnp.stack([jnp.stack([-1.0 / tau, zero]), jnp.stack([zero, zero])])
    return LinearPlant(A=A, B=jnp.stack([gain / tau, zero]), C=jnp.array([1.0, 0.0], jnp.float32))


def second_order(gain, tau, zeta) -> LinearPlant:
    """`K/(τ² s² + 2ζτ s + 1)`: states `(y, ẏ)`; `tau` τ_s [s], `zeta` ζ (damping ratio)."""
    gain, tau, zeta = (jnp.asarray(v, jnp.float32) for v in (gain, tau, zeta))
    A = jnp.stack([jnp.stack([jnp.zeros((), jnp.float32), jnp.ones((), jnp.float32)]),
                   jnp.stack([-1.0 / tau**2, -2.0 * zeta / tau])])
    return LinearPlant(A=A, B=jnp.stack([jnp.zeros((), jnp.float32), gain / tau**2]),
                       C=jnp.array([1.0, 0.0], jnp.float32))


def lag_chain(gain, tau, n: int = 3) -> LinearPlant:
    """`K/(τ s + 1)ⁿ` as `n` lags in series; the output is the last lag's state."""
    gain, tau = jnp.asarray(gain, jnp.float32), jnp.asarray(tau, jnp.float32)
    A = (-jnp.eye(n) + jnp.eye(n, k=-1)) / tau
    B = jnp.zeros(n).at[0].set(gain / tau)
    return LinearPlant(A=A.astype(jnp.float32), B=B.astype(jnp.float32), C=jnp.eye(n)[-1].astype(jnp.float32))


def derivative(plant: LinearPlant, x: jax.Array, u: jax.Array) -> jax.Array:
    """float32 [n] `ẋ = A x + B u` for state `x` [n] and input `u` [] (input units)."""
    return plant.A @ x + plant.B * u


def output(plant: LinearPlant, x: jax.Array) -> jax.Array:
    """float32 [] `y = C·x`."""
    return plant.C @ x


def output_rate(plant: LinearPlant, x: jax.Array, u: jax.Array) -> jax.Array:
    """float32 [] `ẏ = C·(A x + B u)` [y units per s]."""
    return plant.C @ derivative(plant, x, u)


def rk4_step(plant: LinearPlant, x: jax.Array, u: jax.Array, dt: float, substeps: int = 1) -> jax.Array:
    """float32 [n] state after `dt` [s] with `u` held, by `substeps` classic RK4 steps."""
    h = dt / substeps

    def one(x, _):
        k1 = derivative(plant, x, u)
        k2 = derivative(plant, x + 0.5 * h * k1, u)
        k3 = derivative(plant, x + 0.5 * h * k2, u)
        k4 = derivative(plant, x + h * k3, u)
        return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4), None

    if substeps == 1:
        return one(x, None)[0]
    return jax.lax.scan(one, x, None, length=substeps)[0]


def step_response(plant: LinearPlant, dt: float, steps: int, amplitude: float = 1.0,
                  substeps: int = 1) -> jax.Array:
    """float32 [steps + 1] open-loop `y(k·dt)`, k = 0…steps, for a step `u = amplitude` at t = 0
    from rest."""
    x0 = jnp.zeros(plant.A.shape[0], jnp.float32)

    def body(x, _):
        x = rk4_step(plant, x, jnp.float32(amplitude), dt, substeps)
        return x, output(plant, x)

    _, ys = jax.lax.scan(body, x0, None, length=steps)
    return jnp.concatenate([output(plant, x0)[None], ys])


def delay_push(buffer: jax.Array, u: jax.Array, delay_steps: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Input dead time as a delay line: pushes `u` [] into `buffer` float32 [L + 1] (newest
    first) and returns `(buffer', u applied)`: the input of `delay_steps` control steps ago
    (int32 [], clipped to [0, L]; 0: `u` itself)."""
    buffer = jnp.concatenate([jnp.reshape(u, (1,)), buffer[:-1]])
    index = jnp.clip(delay_steps, 0, buffer.shape[0] - 1)
    return buffer, buffer[index]
