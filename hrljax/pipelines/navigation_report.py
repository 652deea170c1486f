"""The navigation study's `result.md`: the planner rows per world, means with 95 % bootstrap CIs."""

from __future__ import annotations

COLUMNS = (("success", "success [%]", 100.0, 1), ("collision", "collisions [%]", 100.0, 1),
           ("path_ratio", "path ÷ shortest", 1.0, 3), ("time_to_goal_s", "time to goal [s]", 1.0, 1),
           ("compute_ms", "compute per decision [ms]", 1.0, 2))
"""(key, header, scale, digits) of each table column."""


def cell(ci: dict, scale: float, digits: int) -> str:
    """`mean [low, high]` (× `scale`), `–` without values."""
    if not ci["n"]:
        return "–"
    return f"{scale * ci['mean']:.{digits}f} [{scale * ci['low']:.{digits}f}, {scale * ci['high']:.{digits}f}]"


def table(result: dict) -> list[str]:
    """One row per world and planner."""
    lines = ["| world | planner | " + " | ".join(h for _, h, _, _ in COLUMNS) + " |",
             "|---|---|" + "---|" * len(COLUMNS)]
    for world, rows in result["results"].items():
        for name, row in rows.items():
            lines.append(f"| {world} | {name} | " + " | ".join(cell(row["intervals"][k], s, d) for k, _, s, d in COLUMNS)
                         + " |")
    return lines


def markdown(result: dict) -> str:
    """The whole `result.md`."""
    p, cfg, m, t = result["provenance"], result["config"], result["map"], result["timing"]
    n = next(iter(result["pairs"].values()))["n"]
    head = [
        "# Navigation study, planner half: Dijkstra (navfn) and A* with DWA in `house_nav`", "",
        f"Made by `{p['command']}` at commit `{p['commit']}`; CPU: {p['cpu']}; {result['seconds']:.0f} s in all.", "",
        f"The house mapped once from a scripted tour ({m['tour_poses']} scans, known pose, "
        f"{cfg['resolution']} m cells): IoU {m['iou']:.3f} with the ground truth on the seen cells, "
        f"{100 * m['seen']:.1f} % of the cells seen; lethal inflation {cfg['inflation']} m.", "",
        f"{n} seeded start–goal pairs per world, connected on that world's ground-truth grid (the same pairs for both "
        f"planners); furniture moved by up to {cfg['furniture_shift']} m per axis after mapping; time limit "
        f"{cfg['episode_length']} steps of 0.25 s. Mean over episodes with its 95 % bootstrap CI: `mean [low, high]` "
        "(the planners and DWA are deterministic, so the spread is over pairs). Path ÷ shortest and time to goal "
        "average the successful episodes; compute per decision is one DWA decision "
        f"({t['dwa_decision_ms']:.2f} ms) plus the planner's query time spread over the episode's decisions.", "",
    ]
    if not result.get("complete", True):
        head += ["Partial record: the worlds below only, of the three the pipeline runs.", ""]
    plans = [f"- {k.removesuffix(' plan_ms')}: {v:.1f} ms per query" for k, v in t.items() if k.endswith("plan_ms")]
    return "\n".join(head + table(result) + ["", "Planner query times (unbatched, jitted, mean of five pairs' medians):",
                                              ""] + plans) + "\n"
