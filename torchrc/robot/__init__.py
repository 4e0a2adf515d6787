"""The robot: URDF loading, tool-tip kinematics (eq. 1) and the whole-body controller.

    robot = torchrc.robot.load_robot("asimo")      # ToolKinematics
    robot.tool_tips(q, offsets); robot.jacobian(q, offsets)
    torchrc.robot.WholeBodyController(robot).track(targets, offsets)   # ground truth

    urdf.py        read_urdf: the file read and parsed once (pytorch-kinematics' tree)
    tree.py        KinematicTree: the fast evaluation of that tree (frames, tips, Jacobians)
    kinematics.py  ToolKinematics: eq. (1), Jacobians, position and velocity limits
    tasks/         the controller's tasks and limits, one per file
    control.py     WholeBodyController: the tasks composed in one damped least-squares step
    control_loop.py ControlLoop: that step in a control loop, on memory it keeps
    metrics.py     eq. (6), the tool-tip error
    errors.py      KinematicsError, URDFError, UnknownNameError, KinematicsWarning

The lowest layer: it knows nothing of data, networks or sweeps.
"""

from torchrc.robot.control import ControllerSettings, SolveResult, Step, WholeBodyController
from torchrc.robot.control_loop import ControlLoop
from torchrc.robot.errors import KinematicsError, KinematicsWarning, UnknownNameError, URDFError
from torchrc.robot.kinematics import ToolKinematics
from torchrc.robot.load import load_robot
from torchrc.robot.metrics import tool_tip_distances, tool_tip_error
from torchrc.robot.tree import KinematicTree

__all__ = ["ControlLoop", "ControllerSettings", "KinematicTree", "KinematicsError",
           "KinematicsWarning", "SolveResult", "Step", "ToolKinematics", "URDFError",
           "UnknownNameError", "WholeBodyController", "load_robot", "tool_tip_distances",
           "tool_tip_error"]
