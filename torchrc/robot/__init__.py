"""The robot: URDF loading, tool-tip kinematics (eq. 1) and the whole-body controller.

    robot = torchrc.robot.load_robot("asimo")      # ToolKinematics
    robot.tool_tips(q, offsets); robot.jacobian(q, offsets)
    torchrc.robot.WholeBodyController(robot).track(targets, offsets)   # ground truth

The lowest layer: it knows nothing of data, networks or sweeps.
"""

from torchrc.robot.control import ControllerSettings, SolveResult, WholeBodyController
from torchrc.robot.kinematics import KinematicsError, ToolKinematics
from torchrc.robot.load import load_robot
from torchrc.robot.metrics import tool_tip_distances, tool_tip_error

__all__ = ["ControllerSettings", "KinematicsError", "SolveResult", "ToolKinematics",
           "WholeBodyController", "load_robot", "tool_tip_distances", "tool_tip_error"]
