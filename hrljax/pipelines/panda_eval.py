"""The Panda study's controllers and their evaluation (`hrljax.pipelines.panda`): the trained
runs as per-seed jittable policies (the monolithic controller, the hybrid switching between
seed i's sub-controllers), their episode sums on random episodes and on the fixed scenarios,
the rates summarised over seeds, and the video of both controllers in one scenario."""

from __future__ import annotations

import pathlib

import jax
import jax.numpy as jnp
import numpy as np

from hrljax.agents.hrl.hybrid import hybrid_action
from hrljax.agents.hrl.select import FrozenWorker
from hrljax.agents.runs import load_run, without_buffers
from hrljax.envs.panda import SCENARIOS, evaluation_env, scenario_params
from hrljax.eval.episodes import episode_metrics, seeds_episode_metrics
from hrljax.pipelines.stages import timed
from hrljax.video import NoGL, default_suffix, record_episode, render


def seed_params(loaded) -> object:
    """The run's training state per seed without replay buffers ([seeds, ...] leaves)."""
    return without_buffers(loaded.state, batch_dims=1)


def rates(out: dict) -> dict:
    """Per-seed success rate, collision rate, mean return and mean minimum distance from the
    episode sums `out` (each [seeds, episodes])."""
    return {"success": out["success"].mean(-1), "collision": out["collision"].mean(-1),
            "return": out["return"].mean(-1), "d_min_avg": (out["d_min"] / out["length"]).mean(-1),
            "table": (out["table"] > 0).mean(-1)}


def summary(per_seed: dict) -> dict:
    """`{name: {"mean", "std", "per_seed"}}` of per-seed values `{name: [seeds]}`."""
    return {k: {"mean": float(np.mean(v)), "std": float(np.std(v)), "per_seed": [float(x) for x in np.ravel(v)]}
            for k, v in per_seed.items()}


class Controllers:
    """The trained controllers of a pipeline run, as per-seed jittable policies on
    `panda_reach_avoid`; `env` is the monolithic run's env as the Panda study tests on it
    (`hrljax.envs.panda.evaluation_env`)."""

    def __init__(self, dirs: dict):
        self.loaded = {name: load_run(d) for name, d in dirs.items()}
        self.env = evaluation_env(self.loaded["monolithic"].env)
        self.params = {name: seed_params(run) for name, run in self.loaded.items()}

    def flat(self, name: str, obs_slice: slice = slice(None)):
        """`policy(params_i, state, key)` of a DDPG run acting on (a slice of) the 20-state."""
        act = self.loaded[name].trainer.act

        def policy(params, state, key):
            return act(params, state.obs[obs_slice])

        return policy

    def hybrid(self):
        """`policy((reach_i, avoid_i, tau_hyb), state, key)`: Algorithm 2 over seed i's pair."""
        cfg = self.env.unwrapped.config
        reach_act, avoid_act = self.loaded["reach"].trainer.act, self.loaded["avoid"].trainer.act

        def policy(params, state, key):
            reach_p, avoid_p, tau = params
            reach = FrozenWorker("reach", lambda o: reach_act(reach_p, o), tuple(range(17)), tuple(range(7)))
            avoid = FrozenWorker("avoid", lambda o: avoid_act(avoid_p, o), tuple(range(20)), tuple(range(7)))
            action, _ = hybrid_action(state.obs, state.info["d_min"], state.info["d_target"], reach, avoid,
                                      cfg.tau_o, cfg.tau_s, tau)
            return action

        return policy


def evaluate(env, policy, params, key: jax.Array, episodes: int, env_params=None) -> tuple[dict, float]:
    """Episode sums for every seed: `policy(params_i, state, key)` with `params` stacked
    [seeds, ...]; returns `(dict of [seeds, episodes], seconds per episode)`."""
    seeds = int(jax.tree.leaves(params)[0].shape[0])
    run = jax.jit(lambda p, k: seeds_episode_metrics(env, policy, p, k, episodes, params=env_params, on_state=True))
    out, wall = timed(run, params, key)
    return out, wall / (seeds * episodes)


def evaluate_scenarios(env, policy, params, key: jax.Array) -> dict:
    """Each fixed scenario once per seed: success and collision [seeds, scenarios]."""
    scen = jax.tree.map(lambda *x: jnp.stack(x), *[scenario_params(i) for i in range(len(SCENARIOS))])

    def per_seed(p, k):
        one = lambda sp: episode_metrics(env, lambda s, k2: policy(p, s, k2), k, 1, params=sp, on_state=True)  # noqa: E731
        return jax.tree.map(lambda x: x[:, 0], jax.vmap(one)(scen))

    seeds = int(jax.tree.leaves(params)[0].shape[0])
    out, _ = timed(jax.jit(jax.vmap(per_seed)), params, jax.random.split(key, seeds))
    return out


def render_both(ctrl: Controllers, out_dir: pathlib.Path, tau_hyb: float, log=print) -> str | None:
    """One video, both controllers in fixed scenario 0 (seed 0 of each), one after the other."""

    env = ctrl.env
    first = lambda tree: jax.tree.map(lambda x: x[0], tree)  # noqa: E731
    mono_p = first(ctrl.params["monolithic"])
    hyb_p = (first(ctrl.params["reach"]), first(ctrl.params["avoid"]), jnp.float32(tau_hyb))
    mono, hyb = ctrl.flat("monolithic"), ctrl.hybrid()
    key = jax.random.PRNGKey(0)
    episodes = [record_episode(env, lambda s, k: mono(mono_p, s, k), key, params=scenario_params(0), on_state=True),
                record_episode(env, lambda s, k: hyb(hyb_p, s, k), key, params=scenario_params(0), on_state=True)]
    joined = {k: np.concatenate([e[k] for e in episodes]) for k in ("qpos", "mocap_pos", "mocap_quat")}
    try:
        suffix = default_suffix()
        path = str(render(env, joined, out_dir / f"mono_then_hybrid{suffix}", camera="side"))
        log(f"[panda] video (monolithic, then hybrid, scenario 0): {path}")
        return path
    except NoGL as err:
        log(f"[panda] no video: {err}")
        return None
