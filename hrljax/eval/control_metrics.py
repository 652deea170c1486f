"""Control-engineering metrics of closed-loop responses, batched over episodes.

The study ("Application of deep reinforcement learning for control problems", NTNU 2019) compares
controllers by plots only; these are the textbook numbers behind such plots. A response is
sampled at `t_k = k·dt`, k = 0…T−1; the event (setpoint step) happens at index `start`: the
reference is the final setpoint `r = SP[T−1]`, the step starts from `y₀ = y[start]`, its size
is `Δ = r − y₀` and the progress is `p = (y − y₀)/Δ`.

* **rise time** (10–90 %): time from the first `p ≥ 0.1` to the first `p ≥ 0.9` after
  `start`, crossings interpolated linearly [s]; NaN if `p` never reaches 0.9;
* **overshoot** [%]: `100 · max(0, max_k (y_k − r)·sign Δ) / |Δ|` over k ≥ start;
* **settling time** (2 %): from `start` until `|y − r|` last leaves the band `0.02·|Δ|` for
  good, interpolated [s]; 0 if it never leaves it, NaN if the last sample is outside;
* **steady-state error**: `|mean(SP − y)|` over the last 10 % of the samples [y units];
* **IAE** `Σ|e|·dt`, **ISE** `Σe²·dt` over the whole episode [y·s, y²·s];
* **TV(u)** `Σ_k |u_k − u_{k−1}|` [u units]: the input's total variation, the measure of the
  input oscillation the study reports for DDPG.

Rise, overshoot and settling are NaN when `|Δ|` is below `1e-6` (a disturbance scenario has no
setpoint step; its IAE, ISE and TV still apply). All functions are pure `jnp` and `vmap`-able;
`response_metrics` takes any leading batch axes.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

BAND = 0.02
"""Settling band, a fraction of |Δ|."""
TAIL = 0.1
"""Fraction of the samples at the end that the steady-state error averages over."""
METRICS = ("rise_time", "overshoot", "settling_time", "steady_state_error", "iae", "ise", "tv_u")
"""Keys of `response_metrics`' result, in table order."""


def _first_crossing(p: jax.Array, level: float, after: jax.Array, start: jax.Array) -> jax.Array:
    """float32 [] fractional index of the first `p ≥ level` at or after `start` (NaN: never)."""
    hit = after & (p >= level)
    k = jnp.argmax(hit)
    prev = jnp.maximum(k - 1, 0)
    frac = (level - p[prev]) / jnp.where(p[k] != p[prev], p[k] - p[prev], 1.0)
    t = jnp.where(k <= start, k.astype(jnp.float32), prev + jnp.clip(frac, 0.0, 1.0))
    return jnp.where(jnp.any(hit), t, jnp.nan)


def _settling_index(a: jax.Array, band: jax.Array, after: jax.Array, start: jax.Array) -> jax.Array:
    """float32 [] fractional index at which `a = |y − r|` enters `band` for good."""
    n = a.shape[0]
    idx = jnp.arange(n)
    outside = after & (a > band)
    last = jnp.max(jnp.where(outside, idx, -1))
    nxt = jnp.minimum(last + 1, n - 1)
    frac = (a[last] - band) / jnp.where(a[last] != a[nxt], a[last] - a[nxt], 1.0)
    t = last + jnp.clip(frac, 0.0, 1.0)
    t = jnp.where(last < 0, start.astype(jnp.float32), t)
    return jnp.where(last == n - 1, jnp.nan, t)


def _one(y: jax.Array, u: jax.Array, setpoint: jax.Array, dt: float, start: jax.Array) -> dict:
    """Metrics of one response (y, u, setpoint float32 [T]; start int32 [])."""
    n = y.shape[0]
    start = jnp.asarray(start, jnp.int32)
    after = jnp.arange(n) >= start
    r, y0 = setpoint[-1], y[start]
    delta = r - y0
    step = jnp.abs(delta) > 1e-6
    safe = jnp.where(step, delta, 1.0)
    p = (y - y0) / safe
    rise = (_first_crossing(p, 0.9, after, start) - _first_crossing(p, 0.1, after, start)) * dt
    over = 100.0 * jnp.maximum(0.0, jnp.max(jnp.where(after, (y - r) * jnp.sign(safe), -jnp.inf))) / jnp.abs(safe)
    settle = (_settling_index(jnp.abs(y - r), BAND * jnp.abs(safe), after, start) - start) * dt
    e = setpoint - y
    tail = max(int(round(TAIL * n)), 1)
    nan = jnp.float32(jnp.nan)
    return {
        "rise_time": jnp.where(step, rise, nan),
        "overshoot": jnp.where(step, over, nan),
        "settling_time": jnp.where(step, settle, nan),
        "steady_state_error": jnp.abs(jnp.mean(e[-tail:])),
        "iae": jnp.sum(jnp.abs(e)) * dt,
        "ise": jnp.sum(e**2) * dt,
        "tv_u": jnp.sum(jnp.abs(jnp.diff(u))),
    }


def response_metrics(y: jax.Array, u: jax.Array, setpoint: jax.Array, dt: float, start: jax.Array | int = 0) -> dict:
    """The metrics of the module docstring for responses `y`, inputs `u` and setpoints
    `setpoint` (float32 [..., T], the same leading axes) sampled every `dt` [s], each with
    its event at index `start` (int, or int32 [...]). Returns `{name: float32 [...]}` with
    the names of `METRICS`."""
    y, u, setpoint = (jnp.asarray(a, jnp.float32) for a in (y, u, setpoint))
    batch = y.shape[:-1]
    start = jnp.broadcast_to(jnp.asarray(start, jnp.int32), batch)
    def fn(y, u, s, k):
        return _one(y, u, s, dt, k)
    for _ in batch:
        fn = jax.vmap(fn)
    return fn(y, u, setpoint, start)
