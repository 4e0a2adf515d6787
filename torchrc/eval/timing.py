"""One timing helper for the benchmarks and the speed table: ``best_time``.

Warm timings use ``torch.utils.benchmark.Timer`` (its warm-up calls before each measured run, a
clock that synchronises an accelerator, and the caller's thread count: the Timer's default of one
thread is overridden with ``torch.get_num_threads()``, so a caller that wants one thread sets it
itself). Cold timings -- the first call counts, e.g. a constructor, a cache fill or a compile --
cannot use the Timer (it always warms up) and use the same clock on each call instead.
"""

from __future__ import annotations

import timeit
from collections.abc import Callable
from typing import Any, NamedTuple

import torch
from torch.utils import benchmark

__all__ = ["Timing", "best_time"]


class Timing(NamedTuple):
    """The result of ``best_time``.

    Attributes
    ----------
    best : float
        The shortest time per call over the runs (s).
    times : list of float
        The time per call of each run (s).
    out : Any
        The value the last call returned.
    """

    best: float
    times: list[float]
    out: Any


def _clock() -> float:
    if torch.cuda.is_available():
        torch.cuda.synchronize()
    return timeit.default_timer()


def best_time(fn: Callable[[], Any], repeats: int = 5, number: int = 1, min_time: float = 0.0,
              warmup: bool = True) -> Timing:  # fmt: skip
    """Time ``repeats`` runs of ``number`` calls of ``fn`` and keep the best time per call.

    Parameters
    ----------
    fn : callable
        Called without arguments.
    repeats : int, default 5
        The number of measured runs.
    number : int, default 1
        Calls per run (the run's time is divided by it).
    min_time : float, default 0
        With ``min_time > 0``, ``number`` is raised until one run lasts about ``min_time`` s
        (estimated from one warm call), so short calls are timed over many.
    warmup : bool, default True
        True: ``torch.utils.benchmark.Timer.timeit`` (each run follows the Timer's warm-up of
        ``max(number // 100, 2)`` calls). False: nothing runs before the first measured call
        (cold timings; same clock, no Timer).

    Returns
    -------
    Timing
        ``best`` (s per call), ``times`` (s per call of each run), ``out`` (last return value).
    """
    if repeats < 1 or number < 1:
        raise ValueError(f"repeats and number must be >= 1, got {repeats} and {number}")
    last: list[Any] = [None]

    def call() -> None:
        last[0] = fn()

    times: list[float] = []
    if not warmup:
        for _ in range(repeats):
            t0 = _clock()
            for _ in range(number):
                call()
            times.append((_clock() - t0) / number)
        return Timing(min(times), times, last[0])
    timer = benchmark.Timer(stmt="call()", globals={"call": call},
                            num_threads=torch.get_num_threads())  # fmt: skip
    if min_time > 0:
        once = timer.timeit(1).times[0]
        number = max(number, int(min_time / max(once, 1e-9)))
    for _ in range(repeats):
        times.append(timer.timeit(number).times[0])
    return Timing(min(times), times, last[0])
