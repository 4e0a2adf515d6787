"""Readouts against closed forms and hand-computed updates."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torchrc.errors import ReadoutError
from torchrc.readouts import BPDC, LMS, RLS, Ridge


def _data(T=200, F=6, O=2, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(T, F))
    y = x @ rng.normal(size=(F, O)) + 0.3 + 0.01 * rng.normal(size=(T, O))
    return x, y


@given(alpha=st.floats(1e-8, 10.0), washout=st.integers(0, 50))
@settings(max_examples=20, deadline=None)
def test_ridge_is_the_closed_form(alpha, washout):
    x, y = _data()
    ro = Ridge(alpha).fit(x, y, washout=washout)
    X = np.hstack([x[washout:], np.ones((len(x) - washout, 1))])
    reg = alpha * np.eye(X.shape[1])
    reg[-1, -1] = 0.0
    sol = np.linalg.solve(X.T @ X + reg, X.T @ y[washout:])
    np.testing.assert_allclose(ro.weight.numpy(), sol[:-1].T, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(ro.bias.numpy(), sol[-1], rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(ro(x).numpy(), x @ sol[:-1] + sol[-1], rtol=1e-8, atol=1e-10)


def test_ridge_batched_and_partial_fit_equal_one_fit():
    x, y = _data(T=300)
    full = Ridge(1e-3).fit(x, y)
    part = Ridge(1e-3).partial_fit(x[:100], y[:100]).partial_fit(x[100:], y[100:])
    torch.testing.assert_close(part.weight, full.weight, rtol=1e-10, atol=1e-12)
    batched = Ridge(1e-3).fit(np.stack([x[:150], x[150:]], 1), np.stack([y[:150], y[150:]], 1))
    torch.testing.assert_close(batched.weight, full.weight, rtol=1e-10, atol=1e-12)


def test_ridge_bad_input():
    x, y = _data(T=20)
    with pytest.raises(ReadoutError, match="washout"):
        Ridge().fit(x, y, washout=20)
    with pytest.raises(ReadoutError, match="NaN"):
        Ridge().fit(np.where(np.arange(20)[:, None] == 3, np.nan, x), y)
    with pytest.raises(ReadoutError, match="do not match"):
        Ridge().fit(x, y[:10])
    with pytest.raises(ReadoutError, match="singular"):
        Ridge(0.0).fit(np.ones((20, 3)), y)
    with pytest.raises(ReadoutError, match="not fitted"):
        Ridge()(x)


@pytest.mark.parametrize("forgetting", [1.0, 0.99])
def test_rls_is_weighted_least_squares(forgetting):
    """After n rows, RLS holds argmin sum_t lambda^(n-t) |d - W x~|^2 + delta lambda^n |W|^2."""
    x, y = _data(T=80, F=4)
    delta = 1e-2
    ro = RLS(forgetting=forgetting, delta=delta)
    for t in range(len(x)):
        ro.partial_fit(torch.as_tensor(x[t]), torch.as_tensor(y[t]))
    n = len(x)
    X = np.hstack([x, np.ones((n, 1))])
    lw = forgetting ** (n - 1 - np.arange(n))
    A = (X * lw[:, None]).T @ X + delta * forgetting ** n * np.eye(5)
    sol = np.linalg.solve(A, (X * lw[:, None]).T @ y)
    np.testing.assert_allclose(ro.weight.numpy(), sol[:-1].T, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(ro.bias.numpy(), sol[-1], rtol=1e-7, atol=1e-9)


def test_lms_and_bpdc_steps_by_hand():
    x, y = _data(T=3, F=4, O=2)
    for cls, kw in ((LMS, dict(lr=0.1)), (BPDC, dict(lr=0.25, eps=0.002))):
        ro = cls(**kw)
        W = np.zeros((2, 5))
        for t in range(3):
            xa = np.append(x[t], 1.0)
            e = y[t] - W @ xa
            scale = kw["lr"] / (xa @ xa + kw["eps"]) if cls is BPDC else kw["lr"]
            W = W + scale * np.outer(e, xa)
            ro.partial_fit(torch.as_tensor(x[t]), torch.as_tensor(y[t]))
            np.testing.assert_allclose(ro.error.numpy(), e, rtol=1e-12)
        np.testing.assert_allclose(ro.weight.numpy(), W[:, :4], rtol=1e-12)
        np.testing.assert_allclose(ro.bias.numpy(), W[:, 4], rtol=1e-12)


def test_online_fit_with_washout_learns():
    x, y = _data(T=2000, F=4)
    ro = BPDC(lr=0.5).fit(x, y, washout=10, epochs=2)
    err = np.sqrt(((ro(x).numpy() - y) ** 2).mean())
    assert err < 0.05  # the noise is 0.01; the untrained readout's error is ~2


@pytest.mark.parametrize("bad", [dict(forgetting=0.0), dict(forgetting=1.1), dict(delta=0.0)])
def test_rls_bad_parameters(bad):
    with pytest.raises(ReadoutError):
        RLS(**bad)


@pytest.mark.parametrize("make", [lambda: LMS(0.05), lambda: BPDC(0.3, eps=0.01),
                                  lambda: RLS(forgetting=0.98, delta=1e-2),
                                  lambda: LMS(0.05, bias=False)])  # fmt: skip
def test_single_rows_by_address_equal_the_array_route(make):
    """partial_fit(x_t, d_t) with tensors goes by address; rows given as (n, F) go through
    the array route: bitwise the same weights and errors, also after lr changes, a deepcopy
    (its own buffers) and rows of other forms in between."""
    import copy
    import pickle

    x, y = _data(60)
    xt, yt = torch.as_tensor(x), torch.as_tensor(y)
    a, b = make(), make()
    for t in range(30):
        a.partial_fit(xt[t], yt[t])
    b.partial_fit(xt[:30], yt[:30])
    assert torch.equal(a.w_aug, b.w_aug) and torch.equal(a.error, b.error)
    if hasattr(a, "lr"):
        a.lr = b.lr = a.lr / 2  # a changed constant is used at the next row
    c = copy.deepcopy(a)
    p = pickle.loads(pickle.dumps(a))
    for t in range(30, 60):
        a.partial_fit(xt[t], yt[t].reshape(1, -1))
        c.partial_fit(xt[t], yt[t])
        p.partial_fit(xt[t], yt[t])
    b.partial_fit(xt[30:], yt[30:])
    for other in (b, c, p):
        assert torch.equal(a.w_aug, other.w_aug) and torch.equal(a.error, other.error)
    if isinstance(a, RLS):
        assert torch.equal(a.P, b.P) and torch.equal(c.P, b.P)
    w = a.w_aug.clone()
    with pytest.raises(ReadoutError, match="NaN or inf"):
        a.partial_fit(torch.full((6,), np.nan, dtype=torch.float64), yt[0])
    with pytest.raises(ReadoutError, match="NaN or inf"):
        a.partial_fit(xt[0], torch.full((2,), np.inf, dtype=torch.float64))
    with pytest.raises(ReadoutError, match="features"):
        a.partial_fit(torch.zeros(7, dtype=torch.float64), yt[0])
    assert torch.equal(a.w_aug, w)
    neg = torch.tensor(-1j * x[0], dtype=torch.complex128).conj().imag  # negated view
    a.partial_fit(neg, yt[0].to(torch.float32))
    b.partial_fit(xt[0], yt[0].to(torch.float32))
    assert torch.equal(a.w_aug, b.w_aug)
