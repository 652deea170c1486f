"""One thin file per Panda task over the robot base (`hrljax.envs.panda.base`)."""

from hrljax.envs.panda.tasks.avoid import Avoid
from hrljax.envs.panda.tasks.reach import Reach
from hrljax.envs.panda.tasks.reach_avoid import ReachAvoid

TASK_CLASSES = {cls.task: cls for cls in (ReachAvoid, Avoid, Reach)}
"""Task name (`TASKS`) → its env class."""

__all__ = ["TASK_CLASSES", "Avoid", "Reach", "ReachAvoid"]
