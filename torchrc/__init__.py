"""torchrc: reservoir computing and learned whole-body inverse kinematics for humanoid tool use.

Reproduces Rolf, Steil & Gienger, "Learning Flexible Full Body Kinematics for Humanoid Tool Use".

    robot = torchrc.load_robot("asimo")
    q = torchrc.WholeBodyController(robot).track(targets, offsets)     # ground truth
    model = torchrc.load_model("runs/paper/checkpoints/reservoir-seed0.ckpt")
    torchrc.tool_tip_error(robot, model.predict(targets, offsets), targets, offsets)   # eq. (6)
"""

from torchrc import data
from torchrc.control import WholeBodyController
from torchrc.kinematics import ToolKinematics
from torchrc.metrics import tool_tip_error
from torchrc.models import load_model
from torchrc.reservoir import Reservoir
from torchrc.reservoir_ik import ReservoirIK
from torchrc.robot import load_robot

__version__ = "0.1.0"
__all__ = ["ToolKinematics", "load_robot", "load_model", "WholeBodyController", "Reservoir",
           "ReservoirIK", "tool_tip_error", "data"]
