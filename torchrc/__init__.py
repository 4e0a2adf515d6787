"""torchrc: reservoir computing and learned whole-body inverse kinematics for humanoid tool use.

Reproduces Rolf, Steil & Gienger, "Learning Flexible Full Body Kinematics for Humanoid Tool Use".
The subpackages follow the data flow::

    robot (URDF, kinematics, controller) -> data (offsets, patterns, ground truth)
        -> reservoir + optim (network, BPDC, IP) -> models (IK protocol, LightningModules)
        -> eval (eq. 6, sweeps, summaries) -> paper (reproduce, report, figures)

    robot = torchrc.load_robot("asimo")
    q = torchrc.WholeBodyController(robot).track(targets, offsets)     # ground truth
    model = torchrc.load_model("runs/paper/checkpoints/reservoir-seed0.ckpt")
    torchrc.tool_tip_error(robot, model.predict(targets, offsets), targets, offsets)   # eq. (6)
"""

from torchrc import data, datasets, metrics, readouts
from torchrc.hybrid import HybridIK
from torchrc.models import ReservoirIK, load_model
from torchrc.optim import BPDC, IntrinsicPlasticity
from torchrc.reservoir import Reservoir
from torchrc.robot import ToolKinematics, WholeBodyController, load_robot, tool_tip_error

__version__ = "0.1.0"
__all__ = ["BPDC", "HybridIK", "IntrinsicPlasticity", "Reservoir", "ReservoirIK", "ToolKinematics",
           "WholeBodyController", "data", "datasets", "load_model", "load_robot", "metrics", "readouts",
           "tool_tip_error"]
