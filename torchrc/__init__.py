"""torchrc: reservoir computing and learned whole-body inverse kinematics for humanoid tool use.

Reproduces Rolf, Steil & Gienger, "Learning Flexible Full Body Kinematics for Humanoid Tool Use".
"""

from torchrc.kinematics import ToolKinematics
from torchrc.models import load_model
from torchrc.robot import load_robot

__version__ = "0.1.0"
__all__ = ["ToolKinematics", "load_robot", "load_model"]
