"""Runs any hrljax env under Brax's training code (`brax.training.agents.ppo` and friends).

`BraxAdapter` presents a bare hrljax `Env` as a
`brax.envs.base.Env`: the whole hrljax `State` (physics, params, env
bookkeeping) rides in Brax's `pipeline_state`, so Brax's own wrappers (episode length,
auto-reset, vmap) apply unchanged. Actions are Brax's convention, `[-1, 1]^act_dim`, mapped to
the env's declared action box. Discrete envs are not supported (Brax's agents are continuous).

>>> from brax.training.agents.ppo import train as ppo
>>> make_policy, params, metrics = ppo.train(BraxAdapter(hrljax.make("point_maze")), num_timesteps=...)
"""

from __future__ import annotations

import jax
from brax.envs import base as brax_base

from hrljax.envs.base import Env, to_env_action


class BraxAdapter(brax_base.Env):
    """A Brax view of the hrljax env `env` (bare; Brax adds its own time limit and resets).

    Args:
      env: a bare env from `hrljax.make`.
    """

    def __init__(self, env: Env):
        if env.discrete_actions:
            raise ValueError(f"BraxAdapter needs continuous actions; env {env.name!r} is discrete")
        self.env = env

    def reset(self, rng: jax.Array) -> brax_base.State:
        """Brax `reset`: one hrljax episode start, drawn from `rng`."""
        state = self.env.reset(rng)
        return brax_base.State(pipeline_state=state, obs=state.obs, reward=state.reward,
                               done=state.done, metrics=dict(state.metrics))

    def step(self, state: brax_base.State, action: jax.Array) -> brax_base.State:
        """Brax `step`: `action` float32 [act_dim] in [−1, 1]."""
        inner = self.env.step(state.pipeline_state, to_env_action(self.env, action))
        return state.replace(pipeline_state=inner, obs=inner.obs, reward=inner.reward,
                             done=inner.done, metrics={**state.metrics, **inner.metrics})

    @property
    def observation_size(self) -> int:
        return self.env.observation_size

    @property
    def action_size(self) -> int:
        return self.env.action_size

    @property
    def backend(self) -> str:
        return "mjx"

    @property
    def unwrapped(self):
        return self
