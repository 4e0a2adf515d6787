"""Stopping a trial that runs in the driver's own process (``torchrc tune --serial``) on a signal.

A signal handler that raised inside the running trial would surface at whatever bytecode the
trial was executing, and several of those places do not survive it:

- inside SQLAlchemy's session bookkeeping (a per-epoch report to the study): the session is left
  half-changed, its ``close()`` raises ``IllegalStateChangeError`` (an ``Exception``), and the
  trial is recorded as failed with that error instead of "interrupted" (reproduced by raising at
  each of the first 745 bytecode lines of ``trial.report`` + ``record_heartbeat``);
- inside a weakref finalizer: Python prints "Exception ignored ..." and drops the exception, so the
  trial runs on;
- between a lock's acquire and its ``try``: the lock stays held.

So the driver's handler only records the request (``request``); the trial checks it at safe
points and raises ``RunInterrupted`` there: after every training batch and epoch (a Lightning
callback in ``torchrc.distributed.objective``), between builds, fits and scores, and between an
echo-state task's seeds (``check``). A trial therefore stops within one training batch. Trials
running in Ray workers never see a request (their process has none); Ray cancels them.
"""

from __future__ import annotations

from torchrc.errors import RunInterrupted

__all__ = ["request", "clear", "requested", "check"]

_signum: int | None = None


def request(signum: int) -> None:
    """Ask the trial running in this process to stop at its next safe point.

    Parameters
    ----------
    signum : int
        The signal that asked (reported by ``RunInterrupted.signum``).
    """
    global _signum
    _signum = int(signum)


def clear() -> None:
    """Forget a request (the driver calls it when it starts and ends a study)."""
    global _signum
    _signum = None


def requested() -> int | None:
    """The signal of a pending request, or None."""
    return _signum


def check() -> None:
    """A safe point: raise ``RunInterrupted`` if a stop was requested.

    Raises
    ------
    RunInterrupted
        A stop was requested.
    """
    if _signum is not None:
        raise RunInterrupted(_signum)
