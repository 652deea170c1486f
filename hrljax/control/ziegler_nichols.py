"""Ziegler–Nichols tuning, computed on the plant: the ultimate gain and period are found by a gain
sweep of the sampled proportional loop, then the classic table gives the PID.

The ultimate gain K_u is the proportional gain at which the closed loop `u = −K·y` (setpoint 0,
started from `x₀ = 1`) neither decays nor grows; T_u is the period of that oscillation. The
sweep doubles K until the loop grows, then bisects; growth is the RMS of y over the last quarter
of the horizon against the quarter before it (phase-free, and the faster modes have died out by
then). The loop is the controller as it runs: a control step of `dt` with the input held, the
delay line of the dead time, no output limit (the test is of the linear loop). A continuous
first- or second-order lag alone has no finite K_u; sampled at `dt` it has one, which is what a
PID running at that `dt` meets (the study's second-order plant at Δt = 0.1 s: K_u ≈ 7.6).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from hrljax.envs.control import plants


class Ultimate(NamedTuple):
    """The result of `ultimate_gain`."""

    gain: float
    """K_u [u per y]."""
    period: float
    """T_u [s]."""


@functools.partial(jax.jit, static_argnames=("dt", "steps", "delay_steps", "substeps"))
def _proportional_loop(plant: plants.LinearPlant, k: jax.Array, dt: float, steps: int, delay_steps: int,
                       substeps: int) -> jax.Array:
    """float32 [steps] y of the loop `u = −k·y` from `x₀ = 1`."""

    def body(carry, _):
        x, buffer = carry
        buffer, u = plants.delay_push(buffer, -k * plants.output(plant, x), jnp.int32(delay_steps))
        x = plants.rk4_step(plant, x, u, dt, substeps)
        return (x, buffer), plants.output(plant, x)

    x0 = jnp.ones(plant.A.shape[0], jnp.float32)
    _, ys = jax.lax.scan(body, (x0, jnp.zeros(delay_steps + 1, jnp.float32)), None, length=steps)
    return ys


def _growth(ys: np.ndarray) -> float:
    """RMS of the last quarter of `ys` over the RMS of the quarter before."""
    q = len(ys) // 4
    last, before = ys[-q:], ys[-2 * q:-q]
    return float(np.sqrt(np.mean(last**2)) / max(np.sqrt(np.mean(before**2)), 1e-30))


def _period(ys: np.ndarray, dt: float) -> float:
    """2 × the mean spacing of the sign changes of the second half of `ys` [s] (interpolated)."""
    half = ys[len(ys) // 2:]
    idx = np.nonzero(np.signbit(half[:-1]) != np.signbit(half[1:]))[0]
    if len(idx) < 3:
        return math.inf
    t = (idx + half[idx] / (half[idx] - half[idx + 1])) * dt
    return float(2.0 * np.mean(np.diff(t)))


def ultimate_gain(plant: plants.LinearPlant, dt: float, horizon: float = 200.0, delay_steps: int = 0,
                  substeps: int = 1, k_max: float = 1e4, tol: float = 1e-3) -> Ultimate:
    """K_u and T_u of `plant` under a proportional controller sampled at `dt` [s] (module
    docstring), simulated for `horizon` [s]; bisection to a relative `tol`.

    Raises:
      ValueError: no gain up to `k_max` destabilises the loop (no finite ultimate gain).
    """
    steps = int(round(horizon / dt))

    def run(k):
        return np.asarray(_proportional_loop(plant, jnp.float32(k), dt, steps, delay_steps, substeps), np.float64)

    lo, hi = 0.0, 1.0
    while _growth(run(hi)) < 1.0:
        lo, hi = hi, 2.0 * hi
        if hi > k_max:
            raise ValueError(f"no proportional gain up to k_max={k_max} destabilises the loop; "
                             "the plant has no finite ultimate gain at this dt")
    while hi - lo > tol * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _growth(run(mid)) < 1.0 else (lo, mid)
    return Ultimate(gain=0.5 * (lo + hi), period=_period(run(0.5 * (lo + hi)), dt))


ZN_TABLE = {"P": (0.5, None, None), "PI": (0.45, 1 / 1.2, None), "PID": (0.6, 0.5, 0.125)}
"""Classic Ziegler–Nichols rules: K_p = a·K_u, T_i = b·T_u, T_d = c·T_u."""


def zn_gains(ultimate: Ultimate, rule: str = "PID") -> np.ndarray:
    """float64 [3] `(K_p, K_i, K_d)` of the classic ZN `rule` (P, PI or PID):
    `K_i = K_p/T_i`, `K_d = K_p·T_d`."""
    if rule not in ZN_TABLE:
        raise ValueError(f"rule={rule!r}: expected one of {', '.join(ZN_TABLE)}")
    a, b, c = ZN_TABLE[rule]
    kp = a * ultimate.gain
    ki = 0.0 if b is None else kp / (b * ultimate.period)
    kd = 0.0 if c is None else kp * c * ultimate.period
    return np.array([kp, ki, kd])
