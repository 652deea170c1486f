"""DWA: reaches a goal in an empty world, never takes a trajectory that collides, stops at a wall it
cannot pass, keeps to the dynamic window, and runs as a policy under the episode evaluator."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hrljax
from hrljax.envs.house import geometry
from hrljax.eval.episodes import episode_metrics
from hrljax.nav import dwa as D
from hrljax.nav import planners

CFG = D.DWAConfig(vx_samples=10, vth_samples=16)
NO_DISCS = jnp.zeros((0, 3))
FAR = jnp.array([(100.0, 100.0, 0.1, 0.1)])           # an empty world: one box out of range
WALL = jnp.array([(1.5, 0.0, 0.05, 2.0)])             # a 4 m wall across the way, face at x = 1.45


def drive(boxes, start, goal, n_steps, plan=None):
    """`n_steps` DWA decisions, the robot moving as `house_nav` moves it (0.25 s chords). Returns
    poses [T, 3], commands [T, 2] and, per step, the true clearance of the chosen trajectory's
    poses and of the pose reached [T] [m]."""
    path = (plan or D.straight_line())(start[:2], goal)

    def step(carry, _):
        pose, vel = carry
        ranges = geometry.scan(pose, boxes, NO_DISCS, 360, 0.12, 3.5)
        c = D.choose(pose, vel, ranges, path, CFG)
        v, w = c.command
        mid = pose[2] + w * CFG.dt / 2
        nxt = jnp.stack([pose[0] + v * CFG.dt * jnp.cos(mid), pose[1] + v * CFG.dt * jnp.sin(mid), pose[2] + w * CFG.dt])
        traj_clear = jnp.min(jax.vmap(lambda p: geometry.clearance(p, boxes, NO_DISCS))(c.trajectory[:, :2]))
        return (nxt, c.command), (nxt, c.command, traj_clear, geometry.clearance(nxt[:2], boxes, NO_DISCS))

    _, out = jax.jit(lambda s: jax.lax.scan(step, (s, jnp.zeros(2)), None, length=n_steps))(start)
    return [np.asarray(x) for x in out]


def test_reaches_a_goal_in_an_empty_world():
    goal = jnp.array([3.0, 2.0])
    poses, _, _, _ = drive(FAR, jnp.array([0.0, 0.0, -1.0]), goal, 100)
    dist = np.linalg.norm(poses[:, :2] - np.asarray(goal), axis=-1)
    assert dist.min() < 0.1                               # 3.6 m at 0.26 m/s: about 14 s = 56 steps


@pytest.mark.parametrize("y0, heading", [(0.0, 0.0), (0.3, 0.2), (-1.0, -0.4)])
def test_never_collides_and_stops_at_a_wall_it_cannot_pass(y0, heading):
    poses, commands, traj_clear, clear = drive(WALL, jnp.array([0.0, y0, heading]), jnp.array([3.0, 0.0]), 80)
    assert (traj_clear >= CFG.robot_radius).all()         # no chosen forward simulation collides
    assert (clear >= CFG.robot_radius).all()              # nor does the robot
    assert (poses[:, 0] < 1.45).all()                     # it never gets past the wall
    assert np.abs(commands[-10:, 0]).max() < 0.05         # and ends (nearly) stopped before it


@pytest.mark.slow
@pytest.mark.parametrize("method", ["navfn", "astar"])
def test_with_a_planned_path_it_gets_round_the_wall_end(method):
    origin, res = (-1.0, -3.0), 0.05                       # a 5 m × 6 m map around the wall
    occ = geometry.occupancy(np.asarray(WALL) + [1.0, 3.0, 0.0, 0.0], np.zeros((0, 3)), res, 5.0, 6.0)
    free = ~planners.inflate(occ, 0.4 / res)                # keep the plan 0.4 m off the wall
    plan = D.grid_planner(free, origin, res, method=method)
    path = np.asarray(plan(jnp.zeros(2), jnp.array([3.0, 0.0])))
    assert np.abs(path[:, 1]).max() > 2.0                  # the plan rounds an end of the wall
    poses, _, traj_clear, clear = drive(WALL, jnp.array([0.0, 0.0, 0.0]), jnp.array([3.0, 0.0]), 160, plan)
    assert (traj_clear >= CFG.robot_radius).all() and (clear >= CFG.robot_radius).all()
    assert poses[:, 1].max() > 1.5                         # it leaves the straight line for the plan
    assert (poses[:, 0] > 1.55).any()                      # gets past the wall's end
    assert np.linalg.norm(poses[:, :2] - [3.0, 0.0], axis=-1).min() < 0.25   # and reaches the goal


def test_the_local_goal_is_bounded_along_the_path():
    # a U-turn: its far leg is 0.3 m from the robot in a straight line but 2.3 m along the path
    legs = [((0.0, 0.0), (1.0, 0.0)), ((1.0, 0.0), (1.0, 0.3)), ((1.0, 0.3), (0.0, 0.3))]
    path = jnp.concatenate([jnp.linspace(jnp.array(a), jnp.array(b), 11)[:-1] for a, b in legs] + [jnp.array([[0.0, 0.3]])])
    target = np.asarray(D.local_goal(jnp.array([0.0, 0.0]), path, CFG))
    # 1.5 m along the path: (0.8, 0.3) on the return leg, not its end (0, 0.3), 0.3 m away in a line
    np.testing.assert_allclose(target, [0.8, 0.3], atol=0.11)


def test_a_boxed_in_robot_stops():
    c = D.choose(jnp.zeros(3), jnp.array([0.2, 0.5]), jnp.full(360, 0.15), D.straight_line()(jnp.zeros(2), jnp.ones(2)), CFG)
    assert int(c.n_valid) == 0 and not np.isfinite(float(c.cost))
    np.testing.assert_array_equal(np.asarray(c.command), [0.0, 0.0])


def test_samples_stay_in_the_dynamic_window_and_wheel_limits():
    vel = jnp.array([0.1, -1.5])
    v, w, ok = (np.asarray(x) for x in D.window(vel, CFG))
    assert v.shape == (CFG.vx_samples * CFG.vth_samples + 1,)
    assert (np.abs(v - 0.1) <= CFG.acc_v * CFG.dt + 1e-6).all() and (np.abs(w + 1.5) <= CFG.acc_w * CFG.dt + 1e-6).all()
    assert (v >= CFG.v_min - 1e-6).all() and (v <= CFG.v_max + 1e-6).all() and (np.abs(w) <= CFG.w_max + 1e-6).all()
    assert ok.any() and (np.abs(v[ok]) + np.abs(w[ok]) * CFG.wheel_separation / 2 <= CFG.v_max + 1e-6).all()
    assert v[-1] == 0.0 and w[-1] == pytest.approx(-1.5 + CFG.acc_w * CFG.dt)   # the stop-nearest sample


def test_runs_as_a_policy_under_episode_metrics_planning_once_per_episode():
    calls = []                                            # plans made, counted where they run
    straight = D.straight_line()

    def counted(start, goal):
        jax.debug.callback(lambda s: calls.append(np.asarray(s).reshape(-1, 2).shape[0]), start)
        return straight(start, goal)

    env = hrljax.make("house_nav", observe_full=True, episode_length=60, max_goal_distance=2.5)
    out = episode_metrics(env, D.dwa_policy(CFG, counted), jax.random.PRNGKey(0), 2)
    jax.block_until_ready(out)
    jax.effects_barrier()
    assert sum(calls) == 2                                # once per episode, not once per step (120)
    assert (np.asarray(out["collision"]) == 0).all()
    # the default plan is the straight segment, which a wall can block: some goals are reached
    assert np.asarray(out["goal"]).sum() >= 1
    assert np.isfinite(np.asarray(out["return"])).all()


@pytest.mark.parametrize("field, value", [("sim_dt", 0.0), ("vx_samples", 1), ("inflation_radius", 0.1),
                                          ("v_max", -0.1)])
def test_config_names_the_bad_field(field, value):
    with pytest.raises(ValueError, match=field):
        D.DWAConfig(**{field: value})
