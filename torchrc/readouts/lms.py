"""Least-mean-squares readouts: LMS and BPDC's normalised rule on states.

For the augmented row ``x~ = [x, 1]`` and the a-priori error ``e = d - W~ x~``::

    LMS:   W~ <- W~ + eta e x~^T
    BPDC:  W~ <- W~ + eta e x~^T / (||x~||^2 + eps)

BPDC (Steil 2004) on the connections into linear outputs without output->output feedback is
exactly this normalised rule (see ``torchrc.optim.BPDC``, which applies it inside the
recurrent network, with the feedback term when outputs feed each other); here it adapts a
readout of collected states, like the other readouts.
"""

from __future__ import annotations

import math

from torchrc.errors import ReadoutError
from torchrc.readouts.online import OnlineReadout

__all__ = ["BPDC", "LMS"]


class LMS(OnlineReadout):
    """LMS readout: ``W~ += lr * e x~^T`` per row.

    Parameters
    ----------
    lr : float
        Learning rate ``eta > 0``.
    bias : bool
        Learn a bias.
    """

    normalised = False

    def __init__(self, lr: float = 1e-3, bias: bool = True, eps: float = 0.0) -> None:
        super().__init__(bias)
        if not (math.isfinite(lr) and lr > 0):
            raise ReadoutError(f"lr must be finite and > 0, got {lr}")
        if not (math.isfinite(eps) and eps >= 0):
            raise ReadoutError(f"eps must be finite and >= 0, got {eps}")
        self.lr, self.eps = float(lr), float(eps)
        self.rule = 1 if self.normalised else 0

    def constants(self) -> tuple:
        return (self.lr, self.eps) + super().constants()[2:]

    def rule_floats(self) -> tuple[float, float, float]:
        """``(lr, eps, 1.0)``.

        Returns
        -------
        tuple[float, float, float]
            The float constants of the update.
        """
        return (self.lr, self.eps, 1.0)


class BPDC(LMS):
    """BPDC's normalised rule on states: ``W~ += lr * e x~^T / (||x~||^2 + eps)`` per row.

    Parameters
    ----------
    lr : float
        ``eta`` (the paper: 0.25 decayed to 0.001; a constant here unless changed).
    eps : float
        ``epsilon > 0`` (Table I: 0.002).
    bias : bool
        Learn a bias.
    """

    normalised = True

    def __init__(self, lr: float = 0.25, eps: float = 0.002, bias: bool = True) -> None:
        if not (math.isfinite(eps) and eps > 0):
            raise ReadoutError(f"eps must be finite and > 0, got {eps}")
        super().__init__(lr, bias, eps)
