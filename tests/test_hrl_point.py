"""`experiments/hrl_point.py`'s bookkeeping: the exact 100-episode window read from HIRO's ring,
and `--resume`, which must continue a run bit for bit and extend its row, and which flags train."""

from __future__ import annotations

import json
import types

import jax
import numpy as np
import pytest

from experiments import hrl_point, hrl_point_report
from hrljax.agents.runs import load_run

# probe_goal's episodes last 30 steps, so 800-step chunks of 8 envs finish episodes every chunk
TINY = dict(num_envs=8, segment_steps=5, chunk_steps=800, learning_starts=400, batch_size=16, updates_per_step=1,
            manager_updates=1, buffer_size=2_000, actor_hidden=(16,), critic_hidden=(16,))


def _ring_after(returns: list[float], size: int = 100) -> types.SimpleNamespace:
    """A state whose worker ring holds `returns` written in order, as HIROWorkerState's update does."""
    ring = np.zeros(size, np.float32)
    for n, r in enumerate(returns):
        ring[n % size] = r
    worker = types.SimpleNamespace(recent=ring[None], recent_count=np.array([len(returns)]))
    return types.SimpleNamespace(worker=worker)


def test_window_from_ring_lists_the_last_returns_oldest_first():
    few = [1.0, 2.0, 3.0]
    assert hrl_point.window_from_ring(_ring_after(few), 100) == [few]
    many = [float(i) for i in range(250)]  # wrapped twice and a half
    assert hrl_point.window_from_ring(_ring_after(many), 100) == [many[-100:]]
    assert hrl_point.window_from_ring(_ring_after(many), 10) == [many[-10:]]
    assert hrl_point.window_from_ring(types.SimpleNamespace(actor=None), 100) is None  # TD3: no ring


def test_resume_continues_the_run_bit_for_bit_and_extends_its_row(tmp_path):
    straight = hrl_point.run("hiro", "probe_goal", 2, 1_600, overrides=TINY, runs_dir=tmp_path / "straight")
    first = hrl_point.run("hiro", "probe_goal", 2, 800, overrides=TINY, runs_dir=tmp_path / "first")
    first["label"] = "first"
    resumed = hrl_point.run("hiro", "probe_goal", 2, 1_600, resume=tmp_path / first["run_dir"], previous=first,
                            runs_dir=tmp_path / "resumed")

    assert straight["window"] == resumed["window"] == "exact"
    assert [c["steps"] for c in resumed["curve"]] == [800, 1_600]
    np.testing.assert_array_equal([c["avg100"] for c in resumed["curve"]], [c["avg100"] for c in straight["curve"]])
    assert np.all(np.isfinite(resumed["final_avg100"]))  # episodes ended: the comparison is not NaN = NaN
    a, b = load_run(straight["run_dir"]).state, load_run(resumed["run_dir"]).state
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(x, y)
    # read back from the run's config.json: the same config (a level's fields spelt `worker.batch_size`)
    assert hrl_point.config_for("hiro", 1_600, hrl_point.parse_overrides(
        [f"{k}={json.dumps(v)}" for k, v in resumed["overrides"].items()], "hiro")) == \
        hrl_point.config_for("hiro", 1_600, straight["overrides"])
    assert resumed["resumed_from"]["chunk"] == 1 and resumed["resumed_from"]["extends"] == "first"
    assert hrl_point_report.window_of(resumed) == "exact"
    g = hrl_point.greedy(resumed["run_dir"], episodes=4)
    assert len(g["success_rate"]) == len(g["mean_return"]) == 2 and all(0 <= x <= 1 for x in g["success_rate"])
    assert g == hrl_point.greedy(straight["run_dir"], episodes=4)  # the same final state, the same episodes

    # the run went on in place: its checkpoint is now at 1,600 steps, where row `first` does not end
    assert resumed["run_dir"] == first["run_dir"] and (first["checkpoint"], resumed["checkpoint"]) == (1, 2)
    with pytest.raises(ValueError, match="ends at 800"):  # a row that is not the run's
        hrl_point.run("hiro", "probe_goal", 2, 2_400, resume=tmp_path / first["run_dir"], previous=first)
    with pytest.raises(ValueError, match="adds no chunk"):
        hrl_point.run("hiro", "probe_goal", 2, 1_600, resume=tmp_path / first["run_dir"], previous=resumed)
    # row `first` still loads the state it ended at
    early = hrl_point.greedy(first["run_dir"], episodes=4, step=first["checkpoint"])
    assert early != g and early == hrl_point.greedy(first["run_dir"], episodes=4, step=1)


def test_evaluation_flags_alone_train_nothing(tmp_path, monkeypatch):
    """`--greedy` without `--algos` or `--envs` evaluates rows already in the JSON; it must
    not train the default (HIRO on PointMaze), which would overwrite its row."""
    trained = []
    monkeypatch.setattr(hrl_point, "run", lambda *a, **k: trained.append(a) or pytest.fail("trained"))
    out = tmp_path / "hrl.json"
    with pytest.raises(SystemExit, match="--greedy point_push:nothing: no row"):
        hrl_point.main(["--greedy", "point_push:nothing", "--out", str(out), "--plot", str(tmp_path / "p.png")])
    assert trained == []
    # with --envs the training runs first, as before
    with pytest.raises(pytest.fail.Exception, match="trained"):
        hrl_point.main(["--envs", "point_fall", "--greedy", "point_push:nothing", "--out", str(out),
                        "--plot", str(tmp_path / "p.png")])
    assert trained == [("hiro", "point_fall", 5, 1_000_000)]


@pytest.mark.slow
def test_a_run_stops_at_the_first_solved_chunk_unless_told_to_keep_going_and_seed_draws_others(monkeypatch):
    monkeypatch.setattr(hrl_point, "SOLVED", -1e9)  # every finite average counts as solved
    stopped = hrl_point.run("hiro", "probe_goal", 2, 1_600, overrides=TINY)
    kept = hrl_point.run("hiro", "probe_goal", 2, 1_600, overrides=TINY, stop_when_solved=False)
    assert [c["steps"] for c in stopped["curve"]] == [800] and stopped["stop_when_solved"]
    assert [c["steps"] for c in kept["curve"]] == [800, 1_600] and not kept["stop_when_solved"]
    assert stopped["solved_at"]["steps"] == kept["solved_at"]["steps"] == 800  # the first crossing, kept
    np.testing.assert_array_equal(kept["curve"][0]["avg100"], stopped["curve"][0]["avg100"])
    other = hrl_point.run("hiro", "probe_goal", 2, 800, overrides=TINY, seed=1)  # another draw of both seeds
    assert other["seed"] == 1 and stopped["seed"] == 0
    assert not np.array_equal(other["curve"][0]["avg100"], stopped["curve"][0]["avg100"])


def test_plot_draws_one_distinct_line_per_row_however_many_rows(monkeypatch, tmp_path):
    """22 rows on one env: every row gets its own line and legend entry (a colour map has at most
    20 colours; zipping rows with it dropped the rest), neighbours never share a colour, and the
    legend sits below the axes, where it hides no curve."""
    import hrljax.eval.plots as plots

    figures = []
    monkeypatch.setattr(plots, "save_figure", lambda fig, path: figures.append(fig))
    curve = [{"steps": s, "avg100": [float(s), 0.0]} for s in (8_000, 16_000)]
    rows = [{"env": "point_push", "algo": "hiro", "label": f"v{i:02d}", "seeds": 2, "seeds_solved": 0,
             "curve": curve} for i in range(22)]
    hrl_point_report.plot(rows, tmp_path / "p.png")
    (ax,) = figures[0].axes
    lines = [ln for ln in ax.get_lines() if ln.get_label().startswith("v")]
    assert [ln.get_label().split()[0] for ln in lines] == [f"v{i:02d}" for i in range(22)]
    assert len(ax.get_legend().get_texts()) == 22
    colours = [ln.get_color() for ln in lines]
    assert all(a != b for a, b in zip(colours, colours[1:]))
    figures[0].canvas.draw()
    renderer = figures[0].canvas.get_renderer()
    assert ax.get_legend().get_window_extent(renderer).y1 < ax.get_window_extent(renderer).y0


def test_draws_groups_a_config_over_its_seed_draws_and_counts_the_crossings(monkeypatch, tmp_path):
    """Rows of one config on two draws of seeds form one group, the longest row of a draw standing
    for it; a config on one draw, or with other env overrides, forms none. A draw crosses at the
    first chunk with every seed ≥ 90 at once; a seed with no finished episode (NaN) is not ≥ 90."""
    import hrljax.eval.plots as plots

    def row(label, curve, seed=None, env_overrides=(), total=24_000, solved=0):
        r = {"env": "point_push", "algo": "hiro", "label": label, "seeds": 2, "seeds_solved": solved,
             "total_steps": total, "overrides": {"freeze_worker_at": 70}, "env_overrides": list(env_overrides),
             "curve": [{"steps": 8_000 * (i + 1), "avg100": a} for i, a in enumerate(curve)],
             "final_avg100": curve[-1], "wall_s": 1.0}
        if seed is not None:
            r["seed"] = seed
        return r

    nan = float("nan")
    rows = [row("a0", [[95, 80], [95, 92]], total=16_000, solved=2),  # draw 0 before --seed existed
            row("a0_long", [[95, 80], [95, 92], [80, 95]], seed=0, solved=1),  # the same run, resumed further
            row("a1", [[95, nan], [95, 85]], seed=1, solved=1),
            row("b1", [[95, 95]], seed=1, env_overrides=["obs_lags=[10]"], solved=2)]
    rows[2]["greedy"] = {"episodes": 10, "success_rate": [1.0, 0.5], "mean_return": [95.0, 20.0]}
    (group,) = hrl_point_report.draws(rows)
    assert group["sets"] == "freeze_worker_at=70"
    assert [d["label"] for d in group["draws"]] == ["a0_long", "a1"]
    assert [d["crossed_at"] for d in group["draws"]] == [16_000, None]
    assert [d["budget"] for d in group["draws"]] == [24_000, 24_000]
    assert group["draws"][1]["greedy_success"] == [1.0, 0.5] and group["draws"][0]["greedy_success"] is None
    text = hrl_point_report.summary(rows)
    assert "| point_push | freeze_worker_at=70 | 1 | a1 | 24,000 | 16,000 | never | 1/2 | 1.00 0.50 |" in text
    assert "**1 of 2 draws crossed** (at 16,000 steps)" in text
    assert "obs_lags=[10]" not in text.split("Draws of seeds")[1]

    figures = []
    monkeypatch.setattr(plots, "save_figure", lambda fig, path: figures.append(fig))
    hrl_point_report.plot_draws([group], tmp_path / "d.png")
    (ax,) = figures[0].axes
    counts = [list(ln.get_ydata()) for ln in ax.get_lines()]
    assert counts == [[1, 2, 1], [1, 1]]
