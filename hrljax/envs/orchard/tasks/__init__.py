"""One thin file per orchard task over the robot base (`hrljax.envs.orchard.base`)."""

from hrljax.envs.orchard.tasks.arm_avoid import ArmAvoid
from hrljax.envs.orchard.tasks.arm_reach import ArmReach
from hrljax.envs.orchard.tasks.base_avoid import BaseAvoid
from hrljax.envs.orchard.tasks.base_reach import BaseReach
from hrljax.envs.orchard.tasks.harvest import Harvest

TASK_CLASSES = {cls.task: cls for cls in (Harvest, ArmReach, ArmAvoid, BaseReach, BaseAvoid)}
"""Task name (`TASKS`) → its env class."""

__all__ = ["TASK_CLASSES", "ArmAvoid", "ArmReach", "BaseAvoid", "BaseReach", "Harvest"]
