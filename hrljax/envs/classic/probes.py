"""Probe environments: tiny tasks with a known right answer, for debugging learning code.

After Andy Jones' "Debugging RL, without the agonizing pain" and rejax's probe tests. Each probe
has a continuous variant (action float32 [1] ∈ [−1, 1]) and a discrete one (2 actions; `step`
takes an int32 [] index, see `discrete_index`), chosen
by `ProbeConfig.discrete`. Observations are float32 [1] inside the declared box [−1, 1].
Every reward is multiplied by the sweepable `reward_scale` (`ProbeParams`, default 1);
the answers below are for scale 1.

- `probe_constant`: obs [0]; reward +1; done every step. Right answer: V = Q = 1.
- `probe_obs_reward`: obs ±1 (a fair coin at reset); one step; reward = obs. V(obs) = obs.
- `probe_two_step`: obs [0], then [1]; reward 0, then +1, and the second step ends the
  episode. V(0) = γ, V(1) = 1.
- `probe_action_reward`: obs [0]; one step; discrete: reward +1 for action 1, −1 for action 0;
  continuous: reward = clip(a, −1, 1), so Q(a) = a. Right answer: action 1 / a → +1.
- `probe_obs_action`: obs ~ U(−1, 1) at reset; one step; reward = obs · a (a signed as above).
  Right answer: a = sign(obs), worth E|obs| = 0.5. The only probe whose best action depends on
  the observation, so an observation attack (`hrljax.attacks`) can hurt it.

Episodes end by themselves (`done = 1`, termination); `episode_length` is only a safety
limit for the time-limit wrapper. Stepping a finished episode without a reset repeats its last
transition (the auto-reset wrapper restarts it instead).
"""

from __future__ import annotations

import abc
import dataclasses
import math

import jax
import jax.numpy as jnp
from flax import struct

from hrljax.envs.base import Bounds, Env, State
from hrljax.envs.classic.mountain_car import discrete_index


@dataclasses.dataclass(frozen=True)
class ProbeConfig:
    """Construction-time settings (`hrljax.make("probe_action_reward", discrete=True)`)."""

    discrete: bool = False
    """Discrete variant (2 actions, an int32 [] index) instead of the continuous float32 [1] ∈ [−1, 1]."""
    episode_length: int = 10
    """Time limit [steps] of the time-limit wrapper; the probes end after 1 or 2 steps anyway."""
    reward_scale: float = 1.0
    """Default factor on every reward (the right answers scale with it)."""

    def __post_init__(self):
        if self.episode_length < 1:
            raise ValueError(f"episode_length must be >= 1, got {self.episode_length!r}")
        if not math.isfinite(self.reward_scale):
            raise ValueError(f"reward_scale must be finite, got {self.reward_scale!r}")


@struct.dataclass
class ProbeParams:
    """Sweepable parameters (pytree leaves: changing them does not recompile)."""

    reward_scale: jax.Array
    """float32 [] — factor on every reward."""


@struct.dataclass
class ProbeData:
    """A probe's state (`State.data`)."""

    t: jax.Array
    """int32 [] — steps taken this episode."""


class ProbeEnv(Env):
    """Shared spaces, params and reset of the probes; subclasses define the transition."""

    deterministic: bool = True
    """True when the reset key changes nothing: every episode starts from the same observation
    (only `probe_obs_reward` and `probe_obs_action` draw theirs from the key)."""

    def __init__(self, config: ProbeConfig = ProbeConfig()):
        self.config = config

    @property
    def observation_bounds(self) -> Bounds:
        """One dimension in [−1, 1] (a nonzero range, so normalisers and attacks can scale by it)."""
        return Bounds(low=[-1.0], high=[1.0])

    @property
    def action_bounds(self) -> Bounds:
        """Continuous: `a ∈ [−1, 1]`; discrete: the index range `[0, 1]`."""
        return Bounds(low=[0.0], high=[1.0]) if self.config.discrete else Bounds(low=[-1.0], high=[1.0])

    @property
    def action_size(self) -> int:
        """Continuous: 1 (the action vector's length); discrete: the number of choices, 2."""
        return 2 if self.config.discrete else 1

    @property
    def discrete_actions(self) -> bool:
        """`config.discrete`."""
        return self.config.discrete

    @property
    def episode_length(self) -> int:
        """Safety time limit [steps] (the probes terminate by themselves)."""
        return self.config.episode_length

    def default_params(self) -> ProbeParams:
        """Reward scale from the config."""
        return ProbeParams(reward_scale=jnp.float32(self.config.reward_scale))

    def _first_obs(self, key: jax.Array) -> jax.Array:
        """float32 [1] observation at reset (default [0])."""
        return jnp.zeros((1,), jnp.float32)

    def reset(self, key: jax.Array, params: ProbeParams | None = None) -> State:
        """A new episode at `t = 0`; reward and done 0."""
        zero = jnp.zeros((), jnp.float32)
        return State(
            data=ProbeData(t=jnp.zeros((), jnp.int32)), obs=self._first_obs(key), reward=zero,
            done=zero, metrics={}, info={}, params=self._params(params),
        )

    def step(self, state: State, action: jax.Array) -> State:
        """One step; `action` float32 [1] (continuous) or int32 [] (discrete)."""
        obs, reward, done = self._transition(state, action)
        return state.replace(
            data=ProbeData(t=state.data.t + 1), obs=obs.astype(jnp.float32),
            reward=(state.params.reward_scale * reward).astype(jnp.float32),
            done=jnp.asarray(done, jnp.float32),
        )

    @abc.abstractmethod
    def _transition(self, state: State, action: jax.Array):
        """`(obs float32 [1], unscaled reward float32 [], done float32 [])` of one step."""

    def _signed_action(self, action: jax.Array) -> jax.Array:
        """float32 [] ∈ [−1, 1]: continuous `clip(a₀, −1, 1)`; discrete +1 for action 1, −1 for 0."""
        if self.config.discrete:
            return 2.0 * discrete_index(action, 2).astype(jnp.float32) - 1.0
        return jnp.clip(jnp.reshape(jnp.asarray(action, jnp.float32), (-1,))[0], -1.0, 1.0)


class ConstantProbe(ProbeEnv):
    """`probe_constant`: obs [0], reward +1, done every step. Right answer: V = Q = 1."""

    def _transition(self, state, action):
        return state.obs, jnp.float32(1.0), 1.0


class ObsRewardProbe(ProbeEnv):
    """`probe_obs_reward`: obs ±1 (fair coin at reset), one step, reward = obs. V(obs) = obs."""

    deterministic = False

    def _first_obs(self, key):
        return jnp.where(jax.random.bernoulli(key), 1.0, -1.0).astype(jnp.float32)[None]

    def _transition(self, state, action):
        return state.obs, state.obs[0], 1.0


class TwoStepProbe(ProbeEnv):
    """`probe_two_step`: obs [0] then [1]; reward 0 then +1, done after step 2. V(0) = γ, V(1) = 1."""

    def _transition(self, state, action):
        second = state.data.t >= 1
        return jnp.ones((1,), jnp.float32), second.astype(jnp.float32), second


class ActionRewardProbe(ProbeEnv):
    """`probe_action_reward`: obs [0], one step; reward +1 / −1 for action 1 / 0 (discrete),
    `clip(a, −1, 1)` (continuous). Right answer: action 1 / `a → +1`, with Q(a) = reward."""

    def _transition(self, state, action):
        return state.obs, self._signed_action(action), 1.0


class ObsActionProbe(ProbeEnv):
    """`probe_obs_action`: obs ~ U(−1, 1), one step, reward = obs · a (signed action). Right
    answer: a = sign(obs); the optimal mean return is E|obs| = 0.5."""

    deterministic = False

    def _first_obs(self, key):
        return jax.random.uniform(key, (1,), jnp.float32, minval=-1.0, maxval=1.0)

    def _transition(self, state, action):
        return state.obs, state.obs[0] * self._signed_action(action), 1.0


PROBES: dict[str, type[ProbeEnv]] = {
    "probe_constant": ConstantProbe,
    "probe_obs_reward": ObsRewardProbe,
    "probe_two_step": TwoStepProbe,
    "probe_action_reward": ActionRewardProbe,
    "probe_obs_action": ObsActionProbe,
}
"""Registry name -> probe class."""
