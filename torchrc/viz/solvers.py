"""The viewer's three solvers behind one call: the learned model (+ refinement), no model, the
controller.

For one query, targets x* (2, 3) and offsets d (2, 3)::

    model       q_ff = clamp(model(x*, d)),        q = up to ``steps`` controller steps from q_ff
    no model    q_ff = the default posture,        q = the same refinement   (HybridIK(None, ...))
    controller  q_ff = None,                        q = controller.solve(x*, d) (iterated to tol)

The errors are eq. (6) per hand, |F(q, d) - x*| (reported in mm). With ``adapt=True`` the model
learns online from its refined answers (feedback-error learning, ``torchrc.hybrid.adapter_for``):
one network step, refinement and update per call; ``history`` is its feed-forward error (m).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import torch

from torchrc.types import TensorLike

if TYPE_CHECKING:
    from torchrc.models.protocol import IKModel
    from torchrc.robot.kinematics import ToolKinematics

__all__ = ["SOLVERS", "Answer", "Solvers", "trained_robot"]

SOLVERS = ("model", "no model", "controller")


def trained_robot(model: Any) -> str:
    """The robot a model was trained for.

    Parameters
    ----------
    model : IKModel
        A trained model.

    Returns
    -------
    str
        Its ``robot`` hyperparameter; the paper's robot ``"asimo"`` when it records none.
    """
    hp = getattr(model, "hparams", None)
    return str(hp.get("robot", "asimo")) if hasattr(hp, "get") else "asimo"


@dataclass
class Answer:
    """One solved query (module docstring): joint angles, eq. (6) errors per hand in metres,
    refinement steps (controller iterations) and the wall time of the call in seconds."""

    solver: str
    q: torch.Tensor
    error: torch.Tensor
    steps: int
    seconds: float
    q_ff: torch.Tensor | None = None
    error_ff: torch.Tensor | None = None
    #: mean over both hands of the feed-forward error (m); None for the controller
    ff_mean: float | None = None


class Solvers:
    """The three solvers for one robot (and optionally a model); see the module docstring.

    The three share one controller.

    Parameters
    ----------
    robot : ToolKinematics
        The robot.
    model : IKModel, optional
        A trained model for it (without one there is no "model" solver).
    steps : int, default 3
        ``HybridIK``'s refinement steps.
    tol : float, default 1e-4
        ``HybridIK``'s tolerance (m).
    """

    def __init__(self, robot: ToolKinematics, model: IKModel | None = None, *, steps: int = 3,
                 tol: float = 1e-4) -> None:
        from torchrc.hybrid import HybridIK
        from torchrc.robot import WholeBodyController

        self.robot, self.model = robot, model
        self.controller = WholeBodyController(robot, backend="auto")
        self.bare = HybridIK(None, robot, steps=steps, tol=tol, controller=self.controller)
        self.hybrid = None if model is None else HybridIK(model, robot, steps=steps, tol=tol,
                                                          controller=self.controller)
        self.adapter = None
        self.history: list[float] = []

    @property
    def names(self) -> tuple:
        """The solvers available: without a model, no "model"."""
        return SOLVERS if self.model is not None else SOLVERS[1:]

    @property
    def can_adapt(self) -> bool:
        """Whether the "model" solver can adapt online (there is a model)."""
        return self.model is not None

    def _errors(self, q, x, d) -> torch.Tensor:
        with torch.no_grad():
            return torch.linalg.vector_norm(self.robot.tool_tips(q, d) - x, dim=-1)

    @torch.no_grad()
    def solve(self, solver: str, targets: TensorLike, offsets: TensorLike, *,
              adapt: bool = False) -> Answer:
        """Answer one query.

        Parameters
        ----------
        solver : str
            One of ``names``.
        targets : TensorLike, shape (2, 3)
            Targets (m).
        offsets : TensorLike, shape (2, 3)
            Tool offsets (m).
        adapt : bool, default False
            With the "model" solver: learn from the refined answer (feedback-error learning).

        Returns
        -------
        Answer
            The joint angles, errors, steps and time.
        """
        if solver not in self.names:
            raise ValueError(f"unknown solver '{solver}'; available are {list(self.names)}")
        rb = self.robot
        x = torch.as_tensor(targets, dtype=rb.dtype, device=rb.device).reshape(2, 3)
        d = torch.as_tensor(offsets, dtype=rb.dtype, device=rb.device).reshape(2, 3)
        if not (torch.isfinite(x).all() and torch.isfinite(d).all()):
            raise ValueError("targets and offsets must be finite")
        t0 = time.perf_counter()
        if solver == "controller":
            res = self.controller.solve(x, d, full=True)
            return Answer(solver, res.q, self._errors(res.q, x, d), int(res.iterations),
                          time.perf_counter() - t0)
        if solver == "model" and adapt:
            return self._adapt(x, d, t0)
        h = self.hybrid if solver == "model" else self.bare
        q_ff = h.feed_forward(x[None], d[None])
        out = h.refine(q_ff, x[None], d[None])
        dt = time.perf_counter() - t0
        e_ff = self._errors(q_ff[0], x, d)
        return Answer(solver, out.q[0], out.residual[0], int(out.steps[0]), dt, q_ff[0], e_ff,
                      float(e_ff.mean()))

    def _adapt(self, x, d, t0) -> Answer:
        torch.set_grad_enabled(True)   # the adapters' update rules may use autograd
        try:
            if self.adapter is None:
                from torchrc.hybrid import adapter_for

                self.adapter = adapter_for(self.model)
            q = self.adapter.track(self.hybrid, x[None], d[None])[0]
        finally:
            torch.set_grad_enabled(False)
        dt = time.perf_counter() - t0
        self.history = list(self.adapter.history)
        return Answer("model", q, self.hybrid.last_residual[0], int(self.hybrid.last_steps[0]),
                      dt, ff_mean=self.history[-1])
