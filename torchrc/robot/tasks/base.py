"""The base of the controller's tasks: what a task contributes to one damped least-squares step.

One step of ``WholeBodyController`` (q (B, n), joint weights W = diag(w))::

    dq = W⁻¹Jᵀ (J W⁻¹Jᵀ + λ² I)⁻¹ err  +  N z          task step + null-space motion
    N z = z - W⁻¹Jᵀ (J W⁻¹Jᵀ + ε I)⁻¹ J z              W-orthogonal null-space projection

A *task* supplies a term of it: the tool-tip task the error ``err`` and its damping λ², the
posture task and the joint-limit avoidance the null-space motion ``z``; a *limit* acts on the
step afterwards (position limits lock and clamp joints, velocity limits scale the step). Tasks
hold their constants in the robot's dtype/device, are built once per controller and are pure:
a method maps tensors to tensors and changes no state.

A user may still change a task's parameters by assigning its attributes
(``ctrl.tool_tips.damping = 0.05``); every such assignment counts in ``Task.edits``, so the
native route re-reads its parameters only after one (``torchrc.robot.native_step``).
"""

from __future__ import annotations

from typing import Any, ClassVar

__all__ = ["CountsEdits", "Task"]


class CountsEdits:
    """Counts every attribute assignment of its instances (tasks and ``WholeBodyController``)
    in the class attribute ``edits``: the native route's cached parameters are valid while it
    is unchanged (read as ``Task.edits``)."""

    #: attribute assignments on any task (and on a ``WholeBodyController``) so far
    edits: ClassVar[int] = 0

    def __setattr__(self, name: str, value: Any) -> None:
        """Assign, and count the assignment in ``edits``.

        Parameters
        ----------
        name : str
            The attribute.
        value : Any
            Its new value.
        """
        object.__setattr__(self, name, value)
        CountsEdits.edits += 1


class Task(CountsEdits):
    """A term of the controller's step (see the module docstring for the step's math).

    Subclasses document their own equation in their docstring and expose it as small methods
    on batched tensors (B leading). ``name`` identifies the task in reports and errors.
    """

    name: str = "task"

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"
