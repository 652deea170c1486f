"""`panda_avoid`: the avoiding sub-controller's env — the state and reward terms of
`panda_reach_avoid` with `p_o = p_s = 10` registered; no workers of its own."""

from __future__ import annotations

from hrljax.envs.panda.tasks.reach_avoid import ReachAvoid


class Avoid(ReachAvoid):
    """`ReachAvoid`'s state and reward under the avoiding controller's scales."""

    task = "avoid"
    workers = None
    """A sub-controller has none."""
