"""The controller's tasks and limits, one per file (mink-style), composed by ``WholeBodyController``.

    ToolTipTask   both tool tips on their targets (the 6-D task, eq. 1), LM-damped
    PostureTask   pull to the default posture in the task's null space (redundancy resolution)
    JointLimits   position limits: avoidance margin, locking, clamping
    VelocityLimit joint speeds: uniform scaling of a step
    GazeTask      the head pan looks at the midpoint of the two targets
"""

from torchrc.robot.tasks.base import Task
from torchrc.robot.tasks.gaze import GazeTask
from torchrc.robot.tasks.limits import JointLimits, VelocityLimit
from torchrc.robot.tasks.posture import PostureTask
from torchrc.robot.tasks.tool_tips import ToolTipTask

__all__ = ["GazeTask", "JointLimits", "PostureTask", "Task", "ToolTipTask", "VelocityLimit"]
