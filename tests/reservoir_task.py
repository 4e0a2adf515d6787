"""Shared by the reservoir tests: a small smooth teaching task and the native-kernel mark."""

import math

import pytest
import torch

from torchrc.reservoir import native

F64 = torch.float64


# The native (numba) route is part of every install: its tests fail, never skip, where it is off.
assert native.available(F64), "the native route is off (TORCHRC_NATIVE=0?)"
#: marks the tests of the native route
needs_native = pytest.mark.native


def task(T=48, R=4, O=3):
    """Inputs u (T, R) and targets d (T, O): phase-shifted sines and cosines over one period."""
    t = torch.arange(T) * 2 * math.pi / T
    u = 0.5 * torch.stack([torch.sin((i + 1) * t + i) for i in range(R)], 1)
    d = torch.stack([0.6 * torch.cos((i + 1) * t) for i in range(O)], 1)
    return u, d
