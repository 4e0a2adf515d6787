"""Where the paper's motions lie for one robot: its workspace, from its description.

``placement(robot)`` -> ``Placement``: the circle centres per hand, the target plane (x of the
centres) and ``scale`` (the robot's arm length / the paper's 0.43 m), and from them every placed
quantity of the paper: the training pattern (Fig. 4), the training radius (10 cm · scale), the
Table II offsets (· scale), the Fig. 6 line and static target, the sweep default offset. For the
ASIMO-like robot (scale 1, centres (0.30, ±0.25, 0.75)) these are exactly the module constants of
``torchrc.data.patterns`` / ``torchrc.data.offsets``.

Sweep parameters (radii, tool lengths) stay in the paper's units; ``Placement.length`` turns one
into metres on this robot.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import torch

from torchrc.data import offsets as _off
from torchrc.data import patterns as _pat

if TYPE_CHECKING:
    from torchrc.types import TensorLike

__all__ = ["Placement", "placement"]


@dataclass(frozen=True)
class Placement:
    """The placed paper motions for one workspace (module docstring).

    Parameters
    ----------
    left_center : tuple of float
        The left hand's circle centre (x, y, z) (m).
    right_center : tuple of float
        The right hand's circle centre (x, y, z) (m).
    scale : float, default 1.0
        The robot's arm length over the paper's 0.43 m.
    """

    left_center: tuple = _pat.LEFT_CENTER
    right_center: tuple = _pat.RIGHT_CENTER
    scale: float = 1.0

    @property
    def is_paper(self) -> bool:
        """Whether this is the paper's placement (scale 1, the paper's centres)."""
        return (self.scale == 1.0 and tuple(self.left_center) == _pat.LEFT_CENTER
                and tuple(self.right_center) == _pat.RIGHT_CENTER)

    @property
    def plane_x(self) -> float:
        """The x of the plane the patterns lie in (m): the right centre's."""
        return float(self.right_center[0])

    def length(self, paper_length: float) -> float:
        """A length of the paper on this robot.

        Parameters
        ----------
        paper_length : float
            A length in the paper's units (m, for the 0.43 m arm).

        Returns
        -------
        float
            ``paper_length · scale`` (m).
        """
        return paper_length * self.scale if self.scale != 1.0 else paper_length

    @property
    def train_radius(self) -> float:
        """The training circles' radius (m), scaled."""
        return self.length(_pat.TRAIN_RADIUS)

    def _offsets(self, table: dict) -> dict:
        if self.scale == 1.0:
            return table
        return {k: v * self.scale for k, v in table.items()}

    @property
    def train_offsets(self) -> dict:
        """Table II training offsets (name -> (2, 3)), scaled."""
        return self._offsets(_off.TRAIN_OFFSETS)

    @property
    def test_offsets(self) -> dict:
        """Table II's test offsets, scaled: name -> (2, 3) [left, right]."""
        return self._offsets(_off.TEST_OFFSETS)

    @property
    def default_offset(self) -> tuple:
        """The default tool offset (x, y, z) (m), scaled."""
        return tuple(self.length(v) for v in _off.DEFAULT_OFFSET)

    @property
    def left_offset(self) -> tuple:
        """The left tool's offset (x, y, z) (m), scaled."""
        return tuple(self.length(v) for v in _off.LEFT_OFFSET)

    def training_pattern(self, n: int = _pat.TRAIN_LENGTH) -> torch.Tensor:
        """The training pattern (Fig. 4) around this placement's centres.

        Parameters
        ----------
        n : int, default ``patterns.TRAIN_LENGTH``
            Number of samples.

        Returns
        -------
        Tensor, shape (n, 2, 3)
            Left and right targets (m).
        """
        if self.is_paper:
            return _pat.training_pattern(n)
        return _pat.training_pattern(n, self.train_radius,
                                     centers=(self.left_center, self.right_center))

    @property
    def line_start(self) -> tuple:
        """The start of the test line (x, y, z) (m)."""
        if self.is_paper:
            return _pat.LINE_START
        x, y, z = self.right_center
        return (x, y - self.length(0.20), z)

    @property
    def line_end(self) -> tuple:
        """The end of the test line (x, y, z) (m)."""
        if self.is_paper:
            return _pat.LINE_END
        x, y, z = self.right_center
        return (x, y + self.length(0.20), z)

    @property
    def static_target(self) -> tuple:
        """The static test targets ((left), (right)) (m): the two centres."""
        return (tuple(self.left_center), tuple(self.right_center))

    def sweep_offset(self, direction: str | TensorLike, paper_length: float) -> torch.Tensor:
        """The Fig. 7 offset ``default + length · Δ/|Δ|`` on this robot.

        Parameters
        ----------
        direction : str or TensorLike
            A direction name of ``torchrc.data.offsets.sweep_offset`` or a vector (3,).
        paper_length : float
            The tool length in the paper's units (scaled here).

        Returns
        -------
        Tensor, shape (2, 3)
            The [left, right] offsets (m).
        """
        if self.scale == 1.0:
            return _off.sweep_offset(direction, paper_length)
        return _off.sweep_offset(direction, self.length(paper_length),
                                 default=self.default_offset, left=self.left_offset)


def placement(robot: Any = None) -> Placement:
    """The placement of a robot's workspace.

    Parameters
    ----------
    robot : ToolKinematics or Description, optional
        Anything with a ``workspace`` (its description's); ``None`` or a robot without one gives
        the paper's placement (the ASIMO-like robot).

    Returns
    -------
    Placement
        The centres and scale of that workspace.
    """
    ws = getattr(robot, "workspace", None)
    if ws is None:
        return Placement()
    return Placement(tuple(ws.left_center), tuple(ws.right_center), float(ws.scale))
