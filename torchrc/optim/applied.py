"""Updates applied outside ``step()``: the bookkeeping BPDC and IP share.

A native kernel (the fused epoch, ``Reservoir.step(..., learn=...)``) applies a rule's update
itself and then reports it here, so the optimizer's state afterwards is the one its own
``step()`` calls would have left: the step count advanced, the last trace marked as applied
(``step()`` on it again is refused) and torch's scheduler told that the optimizer stepped.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from torchrc.compat.torch import mark_step_called

if TYPE_CHECKING:
    from torchrc.reservoir.state import StepTrace

__all__ = ["AppliedSteps"]


class AppliedSteps:
    """Mixin for a ``torch.optim.Optimizer`` whose updates a kernel may apply for it.

    The optimizer keeps ``self._applied`` (the ``StepTrace`` last applied) and refuses a
    ``step()`` on that trace.
    """

    def count_applied(self, trace: StepTrace, n_steps: int) -> None:
        """Record ``n_steps`` updates applied elsewhere (the fused kernel).

        The step count advances, and ``step()`` on ``trace`` is refused.

        Parameters
        ----------
        trace : StepTrace
            The reservoir step of the last of the updates.
        n_steps : int
            Number of updates applied.
        """
        state = self.state[self.param_groups[0]["params"][0]]
        state["step"] = state.get("step", 0) + n_steps
        self._applied = trace
        mark_step_called(self)
