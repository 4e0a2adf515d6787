"""The home posture goal babbling starts from and returns to.

Goal babbling needs one posture the learner knows (Rolf et al. 2010: "a comfortable rest
posture"): the inverse estimate starts as the constant function ``q_home`` and every return home
re-anchors it. ``HOME_POSTURE`` (by joint name, radians / metres; joints not listed are 0, then
clamped to the limits) is a relaxed posture of our choosing: elbows bent ~75°, upper arms slightly
forward and out, hip 2 cm lowered -- it holds both palms roughly in front of the shoulders, near the
training pattern's circle centres. It is a prior a robot designer sets, not a solution computed by
the controller.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:
    from torchrc.robot.kinematics import ToolKinematics

__all__ = ["HOME_POSTURE", "home_vector"]

HOME_POSTURE: dict[str, float] = {
    "hip_z": -0.02,
    "l_shoulder_pitch": -0.3, "l_shoulder_roll": 0.2, "l_elbow": -1.3,
    "r_shoulder_pitch": -0.3, "r_shoulder_roll": -0.2, "r_elbow": -1.3,
}


def home_vector(robot: ToolKinematics, posture: dict[str, float] | None = None) -> torch.Tensor:
    """The home posture in ``robot.joint_names`` order, clamped to the limits.

    Parameters
    ----------
    robot : ToolKinematics
        The robot.
    posture : dict of str to float, optional
        Joint name -> angle, overriding ``HOME_POSTURE`` entries.

    Returns
    -------
    Tensor, shape (n,)
        The home posture.

    Raises
    ------
    KeyError
        An unknown joint name.
    """
    names = list(robot.joint_names)
    values = dict(HOME_POSTURE)
    for k, v in dict(posture or {}).items():
        if k not in names:
            raise KeyError(f"home posture: unknown joint {k!r}; the robot's joints are {names}")
        values[k] = float(v)
    q = torch.zeros(len(names), dtype=robot.dtype)
    for k, v in values.items():
        if k in names:
            q[names.index(k)] = v
    return robot.clamp(q)
