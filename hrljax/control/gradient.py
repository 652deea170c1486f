"""PID tuning by gradient through the closed loop (beyond the study: its plants are differentiable).

The loss of gains `K = (K_p, K_i, K_d)` is the mean over a batch of random scenarios of
`IAE + effort_weight · TV(u)` (`hrljax.eval.control_metrics`' definitions: `Σ|e|·dt` and
`Σ|Δu|`), each scenario run under the PID by `hrljax.envs.control.pid_rollout`. `jax.grad`
goes through the RK4 plant, the delay line and the PID (its output limit and windup clamp pass
zero gradient while saturated). Adam steps the gains, which are clipped back into [0, 10] after
every step (projected gradient); every iteration draws a fresh batch of scenarios, so the gains
fit the scenario distribution rather than a fixed set. The whole descent is one `lax.scan`.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import optax

from hrljax.envs.control import ControlEnv, PIDConfig, pid_config, pid_rollout
from hrljax.envs.control.tuning import GAIN_MAX


@dataclasses.dataclass(frozen=True)
class GradientTuningConfig:
    """Settings of `tune`."""

    iterations: int = 300
    """Adam steps."""
    batch: int = 16
    """Random scenarios per step."""
    learning_rate: float = 0.05
    """Adam's step size [gain units]."""
    effort_weight: float = 0.01
    """Weight of TV(u) = Σ|Δu| [u units] against IAE [y·s] in the loss."""

    def __post_init__(self):
        for field in ("iterations", "batch", "learning_rate"):
            if not getattr(self, field) > 0:
                raise ValueError(f"GradientTuningConfig.{field} must be > 0, got {getattr(self, field)!r}")
        if not self.effort_weight >= 0:
            raise ValueError(f"GradientTuningConfig.effort_weight must be >= 0, got {self.effort_weight!r}")


def scenario_costs(env: ControlEnv, pid: PIDConfig, gains: jax.Array, keys: jax.Array, params=None) -> dict:
    """Per scenario (keys [N]): `iae` and `tv_u` float32 [N] of the PID with `gains` [3]."""
    states = jax.vmap(lambda k: env.reset(k, params))(keys)
    _, traces = jax.vmap(lambda s: pid_rollout(env, pid, s, gains))(states)
    return {"iae": jnp.sum(jnp.abs(traces["error"]), axis=-1) * env.dt,
            "tv_u": jnp.sum(jnp.abs(jnp.diff(traces["u"], axis=-1)), axis=-1)}


def loss(env: ControlEnv, pid: PIDConfig, gains: jax.Array, keys: jax.Array, effort_weight: float,
         params=None) -> jax.Array:
    """float32 [] mean of `IAE + effort_weight·TV(u)` over the scenarios of `keys`."""
    costs = scenario_costs(env, pid, gains, keys, params)
    return jnp.mean(costs["iae"] + effort_weight * costs["tv_u"])


def tune(env: ControlEnv, initial: jax.Array, key: jax.Array,
         config: GradientTuningConfig = GradientTuningConfig(), params=None) -> tuple[jax.Array, jax.Array]:
    """Gains float32 [3] after `config.iterations` projected Adam steps from `initial` [3], and
    the loss of each step float32 [iterations]. `env`: a scenario (e.g. `setpoint_change`)."""
    pid = pid_config(env.config)
    opt = optax.adam(config.learning_rate)
    value_and_grad = jax.value_and_grad(lambda g, k: loss(env, pid, g, k, config.effort_weight, params))

    def body(carry, k):
        gains, opt_state = carry
        value, grad = value_and_grad(gains, jax.random.split(k, config.batch))
        updates, opt_state = opt.update(grad, opt_state, gains)
        gains = jnp.clip(optax.apply_updates(gains, updates), 0.0, GAIN_MAX)
        return (gains, opt_state), value

    initial = jnp.asarray(initial, jnp.float32)
    (gains, _), history = jax.lax.scan(body, (initial, opt.init(initial)), jax.random.split(key, config.iterations))
    return gains, history
