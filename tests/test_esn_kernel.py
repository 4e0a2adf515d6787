"""The echo-state kernel's pieces: the padded row layout, the vector row sums, the tanh blocks."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import torchrc
from torchrc.reservoir import esn_kernel
from torchrc.reservoir.sparse import fixed_rows, padded_rows


def _weights(K, M, P, density, seed, dtype=torch.float64):
    g = torch.Generator().manual_seed(seed)
    w = torch.randn(K, M, P, generator=g, dtype=dtype)
    return w * (torch.rand(K, M, P, generator=g) < density)


@settings(max_examples=40, deadline=None)
@given(K=st.integers(1, 3), M=st.integers(1, 25), P=st.integers(1, 40),
       density=st.floats(0.0, 1.0), seed=st.integers(0, 2**16))
def test_padded_rows_hold_the_same_products(K, M, P, density, seed):
    w = _weights(K, M, P, density, seed)
    pr = padded_rows(fixed_rows(w))
    z = np.random.default_rng(seed).standard_normal((K, P))
    lens = np.diff(pr.row_ptr.astype(np.int64))
    assert (lens % 4 == 0).all()
    for k in range(K):
        rows = pr.order[k * M:(k + 1) * M]
        assert sorted(rows) == list(range(M))  # every row once
        assert (np.diff(lens[k * M:(k + 1) * M]) >= 0).all()  # shortest first
        for s in range(M):
            a, b = int(pr.row_ptr[k * M + s]), int(pr.row_ptr[k * M + s + 1])
            r = rows[s]
            present = set(np.flatnonzero(w[k, r].numpy()))
            assert set(pr.col[a:b].tolist()) <= present  # padding reads the row's own columns
            assert b - a - len(present) < 4
            np.testing.assert_allclose((pr.val[a:b] * z[k, pr.col[a:b]]).sum(),
                                       w[k, r].numpy() @ z[k], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_reservoir_update_row_sums_and_activation(dtype):
    # rows of every length 0 ... 41 (both loops of row_dot: 8 per pass, a last 4), K = 2
    K, M, P = 2, 42, 50
    rng = np.random.default_rng(1)
    w = np.zeros((K, M, P))
    for k in range(K):
        for i in range(M):
            w[k, i, rng.choice(P, (i + 7 * k) % M, replace=False)] = rng.standard_normal()
    w = w.astype(dtype)
    pr = padded_rows(fixed_rows(torch.from_numpy(w)))
    z = rng.uniform(-1, 1, P).astype(dtype)
    gain, bias = rng.uniform(0.5, 2, M).astype(dtype), rng.uniform(-1, 1, M).astype(dtype)
    tol = 1e-12 if dtype == np.float64 else 2e-5
    for k in range(K):
        for act, f in ((1, np.tanh), (0, lambda x: 1 / (1 + np.exp(-x))), (2, lambda x: x)):
            xr, yn = np.empty(M, dtype), np.empty(M, dtype)
            esn_kernel.ensure_helpers()
            esn_kernel.reservoir_update(z, P - M, pr.row_ptr[k * M:(k + 1) * M + 1], pr.col,
                                        pr.val, pr.order[k * M:(k + 1) * M], gain, bias, 1.0,
                                        act, xr, yn)  # fmt: skip
            x = w[k].astype(np.float64) @ z.astype(np.float64)
            np.testing.assert_allclose(xr, x, rtol=tol, atol=tol)
            np.testing.assert_allclose(yn, f(gain * x + bias), rtol=tol, atol=tol)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_tanh_blocks_are_accurate_at_the_edges(dtype):
    edge = [0.0, -0.0, 1e-300 if dtype == np.float64 else 1e-40, -1e-20, 5e-9, 1e-5, -3e-3, 0.5,
            -0.7, 1.5, 9.0, -19.0, 20.0, 20.5, 25.0, -800.0, 1e300 if dtype == np.float64
            else 3e38, math.inf, -math.inf, math.nan]  # fmt: skip
    body = np.random.default_rng(0).uniform(-6, 6, 77).tolist()
    y = np.array(edge + body + edge, dtype=dtype)  # the edge values in blocks and in the tail
    ref = np.tanh(y.astype(np.float64))
    esn_kernel.ensure_helpers()
    esn_kernel.activate_(y, 1)
    assert np.isnan(y[np.isnan(ref)]).all()
    ok = ~np.isnan(ref)
    ulp = np.spacing(np.abs(ref[ok]).astype(dtype)).astype(np.float64)
    err = np.abs(y[ok].astype(np.float64) - ref[ok])
    assert (err <= 4 * np.maximum(ulp, np.finfo(dtype).tiny)).all(), err.max()
    assert (np.signbit(y[ok]) == np.signbit(ref[ok])).all()  # -0 stays -0


def test_float64_tanh_is_within_three_ulp_of_the_exact_value():
    # the float64 blocks compute tanh inline (vecmath: one expm1 polynomial, one division);
    # checked against 40-digit mpmath over the whole range, the split at |x| = 0.55 included
    mp = pytest.importorskip("mpmath")
    rng = np.random.default_rng(7)
    x = np.concatenate([rng.uniform(-1, 1, 600), rng.uniform(0.5, 0.6, 200), rng.normal(0, 4, 400),
                        np.geomspace(1e-10, 20, 200), [0.55, np.nextafter(0.55, 0), 0.173, 0.52]])
    x = x[: x.size // 16 * 16]  # all in 16-blocks (the 4-blocks run the same code, see above)
    y = x.copy()
    esn_kernel.ensure_helpers()
    esn_kernel.activate_(y, 1)
    with mp.workdps(40):
        exact = [mp.tanh(mp.mpf(float(v))) for v in x]
        err = np.array([float(abs(mp.mpf(float(a)) - e)) for a, e in zip(y, exact)])
    ulp = np.spacing(np.abs(np.array([float(e) for e in exact])))
    assert (err <= 3 * ulp).all(), (err / ulp).max()
    assert (y == np.tanh(x)).mean() > 0.5  # most values are the correctly rounded ones


def test_huge_page_advice_leaves_the_states_unchanged(monkeypatch):
    from torchrc.reservoir import esn_fast

    net = torchrc.Reservoir(1, 1, 30, seed=0, dtype=torch.float64)
    u = torch.rand(20_000, 1, dtype=torch.float64)  # (20 000, 30) float64: 4.8 MB of states
    monkeypatch.setattr(esn_fast, "HUGE_PAGES_FROM", 1 << 62)  # off
    plain = net.run(u, reset=True)
    monkeypatch.setattr(esn_fast, "HUGE_PAGES_FROM", 1 << 20)
    advised = net.run(u, reset=True)
    assert torch.equal(plain, advised)
    t = torch.empty(4 << 20, dtype=torch.uint8)
    try:
        thp = open("/sys/kernel/mm/transparent_hugepage/enabled").read()
    except OSError:
        thp = "[never]"
    assert esn_fast.advise_huge_pages(t) == ("[never]" not in thp)
    assert not esn_fast.advise_huge_pages(torch.empty(16, dtype=torch.uint8))  # too small


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_row_sums_are_the_same_with_16_and_32_bit_columns(dtype):
    # the same padded rows with uint16 and uint32 column indices: bitwise the same sums; a
    # network with more than 65536 columns gets uint32 indices
    K, M, P = 1, 37, 300
    w = _weights(K, M, P, 0.3, 5, torch.float64).to(getattr(torch, np.dtype(dtype).name))
    pr = padded_rows(fixed_rows(w))
    assert pr.col.dtype == np.uint16 and pr.order.dtype == np.uint64
    z = np.random.default_rng(2).uniform(-1, 1, P).astype(dtype)
    gain, bias = np.ones(M, dtype), np.zeros(M, dtype)
    esn_kernel.ensure_helpers()
    out = []
    for col in (pr.col, pr.col.astype(np.uint32)):
        xr, yn = np.empty(M, dtype), np.empty(M, dtype)
        esn_kernel.reservoir_update(z, 0, pr.row_ptr, col, pr.val, pr.order, gain, bias, 1.0, 2,
                                    xr, yn)  # fmt: skip
        out.append(xr)
    assert np.array_equal(out[0], out[1])
    np.testing.assert_allclose(out[0], w[0].double().numpy() @ z.astype(np.float64),
                               rtol=1e-5 if dtype == np.float32 else 1e-12, atol=1e-5)
    wide = torch.zeros(1, 3, 70_000, dtype=torch.float64)
    wide[0, 0, [5, 65_535, 65_536, 69_999]] = torch.tensor([1.0, 2.0, 3.0, 4.0]).double()
    wide[0, 2, 66_000] = -1.0
    pw = padded_rows(fixed_rows(wide))
    assert pw.col.dtype == np.uint32
    zw = np.random.default_rng(3).uniform(-1, 1, 70_000)
    xr, yn = np.empty(3), np.empty(3)
    esn_kernel.reservoir_update(zw, 0, pw.row_ptr, pw.col, pw.val, pw.order, np.ones(3),
                                np.zeros(3), 1.0, 2, xr, yn)  # fmt: skip
    np.testing.assert_allclose(xr, wide[0].numpy() @ zw, rtol=1e-12)
