"""The few places where torchrc needs torch internals that have no public API (kept in one file).

* :func:`tensor_version` -- a tensor's in-place version counter (``Tensor._version``), used to
  notice in-place writes to a reservoir's ``weight``/``mask`` (the compiled kernel's sparse layout
  and BPDC's float masks are rebuilt then).
* :func:`has_step_hooks` -- whether ``Optimizer.step`` hooks are registered (per optimizer or
  global); torch offers registration but no query. The online loop calls ``opt.step()`` (which runs
  the hooks) when there are any, and the hook-free :meth:`update` of the rule otherwise.
* :func:`fast_forward_scheduler` -- leave an ``ExponentialLR`` where ``n`` calls of ``step()``
  would, after the fused kernel applied those ``n`` learning rates itself. ``last_epoch`` and
  ``get_last_lr()`` are public; the step counter ``_step_count`` (read by torch's "scheduler
  stepped before optimizer" check) and the ``_last_lr`` cache behind ``get_last_lr()`` are not.

* :func:`run_own_step_hooks` -- mark an optimizer's ``step`` as already wrapped (torch's
  ``hooked`` flag), so ``Optimizer.__init__`` does not wrap it in its profiler/hook wrapper
  (microseconds per call); the step itself then calls the wrapped version whenever hooks are
  registered (:func:`has_step_hooks`), so hooks still run.

If a torch release renames one of these, this file is the one to change.
"""

from __future__ import annotations

import torch
import torch.optim.optimizer as _optimizer_module

__all__ = ["fast_forward_scheduler", "has_step_hooks", "run_own_step_hooks", "tensor_version"]


def tensor_version(t: torch.Tensor) -> int:
    """The in-place version counter of ``t`` (bumped by every in-place write)."""
    return t._version


def has_step_hooks(opt) -> bool:
    """Whether ``opt.step()`` would run pre/post hooks (its own or global ones)."""
    return bool(
        opt._optimizer_step_pre_hooks
        or opt._optimizer_step_post_hooks
        or getattr(_optimizer_module, "_global_optimizer_pre_hooks", None)
        or getattr(_optimizer_module, "_global_optimizer_post_hooks", None)
    )


def fast_forward_scheduler(scheduler, n: int) -> None:
    """Count ``n`` scheduler steps whose learning rates the caller already set in the optimizer's
    ``param_groups``: ``last_epoch``, the step counter and ``get_last_lr()`` end where ``n``
    ``scheduler.step()`` calls would have left them."""
    scheduler.last_epoch += n
    scheduler._step_count += n
    scheduler._last_lr = [g["lr"] for g in scheduler.optimizer.param_groups]


def run_own_step_hooks(plain_step):
    """``step(self, closure=None)`` for an Optimizer subclass from ``plain_step`` (the update,
    under ``torch.no_grad``): without hooks and closure it calls ``plain_step`` directly; else it
    goes through torch's wrapper (profiler range, pre/post hooks) exactly as a plain subclass."""
    hooked = torch.optim.Optimizer.profile_hook_step(plain_step)

    def step(self, closure=None):
        if closure is None and not has_step_hooks(self):
            return plain_step(self)
        return hooked(self, closure)

    step.__doc__, step.__name__, step.__qualname__ = (plain_step.__doc__, "step",
                                                      plain_step.__qualname__)
    step.hooked = True  # torch's flag: Optimizer.__init__ leaves this step unwrapped
    return step
