"""The motions the viewer plays and ``torchrc animate`` records, placed in a robot's workspace.

Every motion is a pair ``(targets (T, 2, 3), offsets (T, 2, 3))`` [left, right] in metres, world
frame, at the controller's sample rate (``torchrc.data.workspace.placement`` puts the paper's
motions on each robot):

* ``circle``: the training pattern (Fig. 4) with the default tool (Table II "default");
* ``circle2x``: the same concurrent circles at twice the training radius (the space test, Fig. 5);
* ``line``: the right tool tip along the Fig. 2b / 6b line, the left one at its circle centre;
* ``eight``: the right tool tip on a figure-eight (a lemniscate of Gerono, ``y = c_y + r sin θ``,
  ``z = c_z + r sin θ cos θ``, r the training radius) in the target plane, the left one at its
  centre. Not a motion of the paper: a closed curve it never trained on;
* ``table2``: the training pattern once with each Table II test offset (x-, y-, z-test) in turn.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import torch

from torchrc.data import patterns as _pat
from torchrc.data.workspace import placement

if TYPE_CHECKING:
    from torchrc.robot.kinematics import ToolKinematics

__all__ = ["ANIMATIONS", "MOTIONS", "motion"]

#: name -> label shown on the viewer's buttons
MOTIONS = {"circle": "training circle", "circle2x": "2x circle", "line": "line",
           "eight": "figure-eight", "table2": "Table II tests"}
#: the motions ``torchrc animate`` offers
ANIMATIONS = ("circle", "line", "eight")


def _with(offset: torch.Tensor, targets: torch.Tensor):
    return targets, offset.to(targets).expand(targets.shape[0], 2, 3).clone()


def motion(name: str, robot: ToolKinematics | None = None,
           n: int | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """The motion ``name`` (module docstring) on ``robot``'s workspace.

    Parameters
    ----------
    name : str
        One of ``MOTIONS``.
    robot : ToolKinematics, optional
        A robot with a workspace (``None``: the paper's, ASIMO-like robot).
    n : int, optional
        Samples (per Table II offset for ``table2``); default 256 for the circles and the
        figure-eight, 50 for the line (the paper's lengths).

    Returns
    -------
    targets, offsets : Tensor, shape (T, 2, 3)
        float64 (m).
    """
    if name not in MOTIONS:
        raise KeyError(f"unknown motion '{name}'; motions are {sorted(MOTIONS)}")
    if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 2):
        raise ValueError(f"n must be an int >= 2 (samples), got {n!r}")
    pl = placement(robot)
    default = pl.train_offsets["default"]
    centers = (pl.left_center, pl.right_center)
    if name in ("circle", "circle2x"):
        radius = pl.train_radius * (2.0 if name == "circle2x" else 1.0)
        return _with(default, _pat.training_pattern(n or _pat.TRAIN_LENGTH, radius,
                                                    centers=centers))
    if name == "line":
        return _with(default, _pat.line(pl.line_start, pl.line_end, n or 50,
                                        left=pl.left_center))
    if name == "eight":
        T = n or _pat.TRAIN_LENGTH
        th = torch.arange(T, dtype=torch.float64) * (2 * math.pi / T)
        r = pl.train_radius
        cx, cy, cz = pl.right_center
        right = torch.stack([torch.full_like(th, cx), cy + r * torch.sin(th),
                             cz + r * torch.sin(th) * torch.cos(th)], dim=-1)
        left = torch.tensor(pl.left_center, dtype=torch.float64).expand(T, 3)
        return _with(default, torch.stack([left, right], dim=1))
    parts = [_with(d, _pat.training_pattern(n or _pat.TRAIN_LENGTH, pl.train_radius,
                                            centers=centers))
             for d in pl.test_offsets.values()]
    return torch.cat([p[0] for p in parts]), torch.cat([p[1] for p in parts])
