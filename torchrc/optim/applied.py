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

__all__ = ["AppliedSteps", "count_steps"]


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
        count_steps((self,), trace, n_steps)


def count_steps(opts: tuple[AppliedSteps, ...], trace: StepTrace, n_steps: int = 1) -> None:
    """``opt.count_applied(trace, n_steps)`` for each optimizer in ``opts``, in order, in one
    call (the per-sample ``learn=`` step counts both of its rules here).

    Parameters
    ----------
    opts : tuple of AppliedSteps
        The optimizers whose updates a kernel applied.
    trace : StepTrace
        The reservoir step of the last of the updates.
    n_steps : int
        Number of updates applied (each optimizer).
    """
    for opt in opts:
        state = opt.state[opt.param_groups[0]["params"][0]]
        state["step"] = state.get("step", 0) + n_steps
        opt._applied = trace
        mark_step_called(opt)
