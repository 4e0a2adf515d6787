"""torchrc.eval.timing.best_time: what it calls, what it returns, which threads it runs on."""

from __future__ import annotations

import time

import pytest
import torch

from torchrc.eval.timing import Timing, best_time


def counter():
    calls = []

    def fn():
        calls.append(torch.get_num_threads())
        return len(calls)

    return fn, calls


@pytest.mark.parametrize("number", [1, 7])
def test_warm_runs_call_after_the_timers_warmup(number):
    fn, calls = counter()
    t = best_time(fn, repeats=3, number=number)
    assert isinstance(t, Timing) and len(t.times) == 3
    assert t.best == min(t.times)
    assert len(calls) == 3 * (number + max(number // 100, 2))  # Timer.timeit's warm-up each run
    assert t.out == len(calls)  # the last call's value


def test_cold_runs_call_nothing_first():
    fn, calls = counter()
    t = best_time(fn, repeats=4, number=2, warmup=False)
    assert len(calls) == 8 and t.out == 8 and len(t.times) == 4


@pytest.mark.parametrize("warmup", [True, False])
def test_time_is_per_call_and_covers_the_call(warmup):
    # a lower bound (the call sleeps 5 ms): a per-run instead of per-call time or a clock that
    # misses the call fails it; no upper bound is asserted (shared machines)
    t = best_time(lambda: time.sleep(0.005), repeats=2, number=3, warmup=warmup)
    assert t.best >= 0.005
    assert min(t.times) >= 0.005


def test_min_time_raises_the_number_of_calls():
    fn, calls = counter()
    best_time(fn, repeats=1, min_time=0.01)
    assert len(calls) > 100  # a ~µs call is repeated until a run lasts ~10 ms


def test_the_callers_thread_count_is_kept():
    before = torch.get_num_threads()
    want = 2 if before != 2 else 1
    torch.set_num_threads(want)
    try:
        fn, calls = counter()
        best_time(fn, repeats=2)
        assert set(calls) == {want}  # Timer's own default would be 1 thread
    finally:
        torch.set_num_threads(before)


def test_bad_counts_are_refused():
    with pytest.raises(ValueError, match="repeats"):
        best_time(lambda: None, repeats=0)
