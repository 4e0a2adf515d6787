"""Intra-op threads for torchrc's small networks: one per process by default.

torchrc's networks are small (a 256-unit GRU, a 300-unit reservoir, an MLP of a few hundred
units on 12 inputs): an intra-op thread pool only adds synchronisation to each of their many tiny
operations, and on a machine that other jobs keep busy the threads wait for each other (one GRU
training step measured 11.8 s with torch's default of 2 threads on a loaded 2-core machine,
0.71 s with 1). Parallelism belongs across runs (seeds, models), not inside one layer.

Every command that trains or evaluates (``torchrc reproduce``, ``fit``, ``sweep``) and
``torchrc.paper.reproduce.reproduce`` therefore run under ``threads_scope``, which sets
``torch.set_num_threads`` to, in order of precedence:

1. the ``threads`` argument (the ``--threads N`` flag),
2. the environment variable ``TORCHRC_THREADS``,
3. ``DEFAULT_THREADS`` (1).

``0`` (or ``TORCHRC_THREADS=0``) keeps torch's own default (``OMP_NUM_THREADS`` or the number of
cores), e.g. for a GPU-free machine running one large model alone.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

__all__ = ["DEFAULT_THREADS", "ENV", "intra_op_threads", "threads_scope"]

#: Intra-op threads when neither the argument nor ``TORCHRC_THREADS`` says otherwise.
DEFAULT_THREADS = 1
#: The environment variable read by ``intra_op_threads``.
ENV = "TORCHRC_THREADS"


def intra_op_threads(threads: int | str | None = None) -> int:
    """The intra-op thread count to use.

    Parameters
    ----------
    threads : int or str, optional
        The count asked for; when absent, ``$TORCHRC_THREADS``; when that is unset or empty,
        ``DEFAULT_THREADS``.

    Returns
    -------
    int
        The count, >= 0 (0 keeps torch's own default).

    Raises
    ------
    ValueError
        The value is not an integer >= 0 (the message names where it came from).
    """
    source, value = ("threads", threads) if threads is not None else (ENV, os.environ.get(ENV))
    if value is None or value == "":
        return DEFAULT_THREADS
    if isinstance(value, bool):
        raise ValueError(f"{source} must be an integer >= 0, got {value!r}")
    try:
        n = int(value)
    except (TypeError, ValueError):
        raise ValueError(f"{source} must be an integer >= 0, got {value!r}") from None
    if n < 0 or (isinstance(value, float) and value != n):
        raise ValueError(f"{source} must be an integer >= 0, got {value!r}")
    return n


@contextlib.contextmanager
def threads_scope(threads: int | str | None = None) -> Iterator[int]:
    """Run the block with ``intra_op_threads`` (``threads``) intra-op threads.

    ``torch.set_num_threads`` is restored after the block.

    Parameters
    ----------
    threads : int or str, optional
        As ``intra_op_threads``.

    Yields
    ------
    int
        The thread count in effect inside the block.
    """
    import torch

    n = intra_op_threads(threads)
    before = torch.get_num_threads()
    if n > 0 and n != before:
        torch.set_num_threads(n)
    try:
        yield torch.get_num_threads()
    finally:
        if torch.get_num_threads() != before:
            torch.set_num_threads(before)
