"""Predictions clamped in their own dtype never lie past the float64 joint limits."""

import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torchrc.models.limits import inward_limits

finite = st.floats(-10, 10, allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=300, deadline=None)
@given(finite, finite)
def test_inward_limits_stay_inside(a, b):
    lower = torch.tensor([min(a, b)], dtype=torch.float64)
    upper = torch.tensor([max(a, b) + 1e-6], dtype=torch.float64)
    lo, hi = inward_limits(lower, upper, torch.float32)
    assert lo.dtype == hi.dtype == torch.float32
    assert lo.double() >= lower and hi.double() <= upper
    assert (lo.double() - lower).abs() < 2e-6 and (upper - hi.double()).abs() < 2e-6


def test_float32_predictions_stay_inside_the_float64_limits():
    from torchrc.baselines.mlp import MLPIK

    from torchrc.data import TRAIN_OFFSETS, training_pattern

    m = MLPIK(hidden=[4]).eval()
    with torch.no_grad():
        m.q_mean.fill_(100.0)                                   # every output far above
    q = m.predict(training_pattern()[:3], TRAIN_OFFSETS["default"], clamp=True)
    assert q.dtype == torch.float32
    assert (q.double() <= m.robot.upper).all()                 # the old clamp: up to 5.5e-8 past
    with torch.no_grad():
        m.q_mean.fill_(-100.0)
    q = m.predict(training_pattern()[:3], TRAIN_OFFSETS["default"], clamp=True)
    assert (q.double() >= m.robot.lower).all()
