"""PyTorch internals torchrc depends on (every read of torch's private state lives here).

* ``tensor_version`` -- a tensor's in-place version counter (``Tensor._version``), used to
  notice in-place writes to a reservoir's ``weight``/``mask`` (the compiled kernel's sparse layout
  and BPDC's float masks are rebuilt then).
* ``mark_written`` -- bump the version counters of tensors whose memory compiled code wrote
  by address (``torch._C._increment_version`` of a tuple, what the public
  ``torch.autograd.graph.increment_version`` calls; before torch 2.3
  ``torch._C._autograd._unsafe_set_version_counter``), as torch's own in-place and ``out=`` ops
  do, so autograd still notices a saved tensor that changed.
* ``storage_handle`` / ``storage_use_count`` -- a storage's C handle (``UntypedStorage._cdata``)
  and the number of strong references to it from C++ (``torch._C._storage_Use_Count``): every
  tensor on it (views, detached aliases) counts, so a kept output buffer nobody references can
  be told apart from one a result still lives on.
* ``has_step_hooks`` -- whether ``Optimizer.step`` hooks are registered (per optimizer or
  global); torch offers registration but no query. The online loop calls ``opt.step()`` (which runs
  the hooks) when there are any, and the hook-free ``update`` of the rule otherwise.
* ``mark_step_called`` -- the scheduler's "was the optimizer stepped" flag (``_opt_called``),
  set when a fused kernel applied an update without ``opt.step()``.
* ``fast_forward_scheduler`` -- leave an ``ExponentialLR`` where ``n`` calls of ``step()``
  would, after the fused kernel applied those ``n`` learning rates itself. ``last_epoch`` and
  ``get_last_lr()`` are public; the step counter ``_step_count`` (read by torch's "scheduler
  stepped before optimizer" check) and the ``_last_lr`` cache behind ``get_last_lr()`` are not.
* ``StatefulModule`` -- an ``nn.Module`` base whose overrides of the private
  ``nn.Module._apply`` (called by ``.to()``, ``.cuda()``, ``.double()``, ...) and
  ``nn.Module._load_from_state_dict`` call two protected hooks, so a subclass keeps plain tensors
  that are neither parameters nor buffers on the module's device and dtype, and can accept state
  dicts written before an entry existed.
* ``run_own_step_hooks`` -- an Optimizer subclass's ``step`` marked as already wrapped
  (torch's private ``hooked`` flag), so ``Optimizer.__init__`` does not wrap it in its
  profiler/hook wrapper (microseconds per call); the step goes through torch's wrapper itself
  whenever hooks are registered or a closure is given, so hooks still run.

If a torch release renames one of these, this file is the one to change (``tests/test_compat.py``
says which).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch
import torch.optim.optimizer as _optimizer_module
from torch import nn

__all__ = ["SUPPORTED", "StatefulModule", "fast_forward_scheduler", "has_step_hooks",
           "mark_step_called", "mark_written", "run_own_step_hooks", "storage_handle",
           "storage_use_count", "tensor_version"]

#: The torch versions this module was checked against: ``(lowest, first unsupported)``, as the
#: ``torch`` requirement of ``pyproject.toml``.
SUPPORTED: tuple[str, str] = ("2.2", "3")


def tensor_version(t: torch.Tensor) -> int:
    """The in-place version counter of a tensor.

    Parameters
    ----------
    t : torch.Tensor
        Any tensor.

    Returns
    -------
    int
        A counter torch bumps on every in-place write to ``t`` (or to a view sharing its storage).
    """
    return t._version


def mark_written(ts: tuple[torch.Tensor, ...]) -> None:
    """Count an in-place write to each tensor (its version counter + 1), as torch's in-place ops
    do, after compiled code wrote their memory by address.

    Parameters
    ----------
    ts : tuple of torch.Tensor
        The written tensors.
    """
    _INCREMENT(ts)


def _increment_all(ts: tuple[torch.Tensor, ...]) -> None:
    """Before torch 2.3 (``_increment_version`` of one tensor only): set every counter."""
    torch._C._autograd._unsafe_set_version_counter(ts, [t._version + 1 for t in ts])


def _pick_increment() -> Callable[[tuple[torch.Tensor, ...]], None]:
    """torch's own ``_increment_version`` where it takes a tuple (one C call, about 4x faster
    than reading and setting each counter), else ``_increment_all``."""
    f = getattr(torch._C, "_increment_version", None)
    with torch.inference_mode(False):   # (imported inside inference mode: still a counter)
        probe = torch.zeros(1)
    try:
        f((probe,))
    except (TypeError, RuntimeError):
        return _increment_all
    return f if probe._version == 1 else _increment_all


_INCREMENT = _pick_increment()


def storage_handle(t: torch.Tensor) -> tuple[torch.UntypedStorage, int]:
    """A tensor's storage object and its C handle, for ``storage_use_count``.

    Parameters
    ----------
    t : torch.Tensor
        A tensor.

    Returns
    -------
    storage : torch.UntypedStorage
        Its storage (torch keeps one Python object per storage: any later
        ``untyped_storage()`` of a tensor on it returns this one); keep it alive while the
        handle is used.
    handle : int
        The storage's C handle.
    """
    st = t.untyped_storage()
    return st, st._cdata


#: ``storage_use_count(handle) -> int``: the strong references to the storage ``handle``
#: (``storage_handle``) from C++ (each tensor on it, a view or a detached alias too, counts one;
#: a Python reference to a tensor counts nothing more). The builtin itself (a per-call check).
storage_use_count = torch._C._storage_Use_Count


def has_step_hooks(opt: torch.optim.Optimizer, *more: torch.optim.Optimizer) -> bool:
    """Whether ``opt.step()`` (or the ``step()`` of any of ``more``) would run step pre- or
    post-hooks.

    Parameters
    ----------
    opt : torch.optim.Optimizer
        The optimizer.
    *more : torch.optim.Optimizer
        Further optimizers, checked in the same call (the global hooks are read once).

    Returns
    -------
    bool
        True when a hook is registered on one of them or globally
        (``register_optimizer_step_*_hook``).
    """
    if getattr(_optimizer_module, "_global_optimizer_pre_hooks", None) \
            or getattr(_optimizer_module, "_global_optimizer_post_hooks", None):  # fmt: skip
        return True
    if opt._optimizer_step_pre_hooks or opt._optimizer_step_post_hooks:
        return True
    for o in more:
        if o._optimizer_step_pre_hooks or o._optimizer_step_post_hooks:
            return True
    return False


def mark_step_called(opt: torch.optim.Optimizer) -> None:
    """Tell a learning-rate scheduler that ``opt`` was stepped, when an update ran without
    calling ``opt.step()`` (a fused kernel applied it): torch's warning "lr_scheduler.step()
    before optimizer.step()" reads the private flag ``_opt_called`` that the scheduler's wrapper
    of ``opt.step`` sets.

    Parameters
    ----------
    opt : torch.optim.Optimizer
        The optimizer whose update was applied.
    """
    opt._opt_called = True


def fast_forward_scheduler(scheduler: torch.optim.lr_scheduler.LRScheduler, n: int) -> None:
    """Count ``n`` scheduler steps whose learning rates the caller already set.

    ``last_epoch``, the step counter and ``get_last_lr()`` end where ``n`` calls of
    ``scheduler.step()`` would have left them; the learning rates themselves are read from the
    optimizer's ``param_groups`` (the caller wrote them there).

    Parameters
    ----------
    scheduler : torch.optim.lr_scheduler.LRScheduler
        The scheduler to advance.
    n : int
        The number of steps already applied.
    """
    scheduler.last_epoch += n
    scheduler._step_count += n
    scheduler._last_lr = [g["lr"] for g in scheduler.optimizer.param_groups]


def run_own_step_hooks(plain_step: Callable[..., Any]) -> Callable[..., Any]:
    """``step(self, closure=None)`` for an Optimizer subclass, calling ``plain_step`` directly.

    Without hooks and without a closure the returned ``step`` calls ``plain_step(self)``;
    otherwise it goes through torch's wrapper (profiler range,
    pre/post hooks) exactly as a plain subclass's ``step`` does. It carries torch's ``hooked``
    flag, so ``Optimizer.__init__`` leaves it unwrapped.

    Parameters
    ----------
    plain_step : callable
        ``plain_step(self, closure=None)``, the optimizer's update (it calls the closure first
        when one is given).

    Returns
    -------
    callable
        The ``step`` method to assign in the class body.
    """
    hooked = torch.optim.Optimizer.profile_hook_step(plain_step)

    def step(self, closure=None):
        if closure is None and not has_step_hooks(self):
            return plain_step(self)
        return hooked(self, closure)

    step.__doc__, step.__name__, step.__qualname__ = (plain_step.__doc__, "step",
                                                      plain_step.__qualname__)
    step.hooked = True  # torch's flag: Optimizer.__init__ leaves this step unwrapped
    return step


class StatefulModule(nn.Module):
    """An ``nn.Module`` whose non-parameter state follows ``.to()`` and ``load_state_dict``.

    A subclass overrides ``_after_apply`` (called after every ``.to()``, ``.cuda()``,
    ``.double()``, ... with the tensor function torch applied to the parameters and buffers) and
    ``_after_load_state_dict`` (called after this module's own entries were loaded). Both do
    nothing here.
    """

    def _after_apply(self, fn: Callable[[torch.Tensor], torch.Tensor]) -> None:
        """Apply ``fn`` to the module's own tensors that are neither parameters nor buffers."""

    def _after_load_state_dict(self, prefix: str, missing_keys: list[str]) -> None:
        """React to a loaded state dict; may remove entries of ``missing_keys`` it tolerates."""

    def _apply(self, fn: Callable[..., Any], recurse: bool = True) -> StatefulModule:
        super()._apply(fn, recurse)
        self._after_apply(fn)
        return self

    def _load_from_state_dict(self, state_dict: dict[str, Any], prefix: str,
                              local_metadata: dict[str, Any], strict: bool,
                              missing_keys: list[str], unexpected_keys: list[str],
                              error_msgs: list[str]) -> None:  # fmt: skip
        super()._load_from_state_dict(state_dict, prefix, local_metadata, strict, missing_keys,
                                      unexpected_keys, error_msgs)  # fmt: skip
        self._after_load_state_dict(prefix, missing_keys)
