"""Datasets against independent computations; metrics against numpy."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.integrate import solve_ivp

import torchrc
from torchrc import datasets as D
from torchrc import metrics as M
from torchrc.errors import DataError


def _mackey_glass_reference(t_end, tau=17.0, x0=1.2):
    """Method of steps with scipy's adaptive RK (DOP853), dense output per delay interval."""
    beta, gamma, p = 0.2, 0.1, 10.0
    pieces = [lambda t: np.full_like(np.asarray(t, dtype=float), x0)]
    t0 = 0.0
    while t0 < t_end:
        hist = pieces[-1]
        t1 = t0 + tau
        sol = solve_ivp(lambda t, x, h=hist: [beta * h(t - tau) / (1 + h(t - tau) ** p)
                                              - gamma * x[0]],
                        (t0, t1), [float(np.asarray(hist(t0)))], method="DOP853",
                        rtol=1e-12, atol=1e-12, dense_output=True)
        pieces.append(lambda t, s=sol: s.sol(t)[0])
        t0 = t1
    def x(t):
        k = min(int(t // tau) + 1, len(pieces) - 1) if t > 0 else 0
        return float(np.asarray(pieces[k](t)))
    return x


def test_mackey_glass_matches_an_independent_integration():
    ref = _mackey_glass_reference(200.0)
    ours = D.mackey_glass(200, dt=1.0, h=0.1, discard=0.0)
    truth = np.array([ref(float(t)) for t in range(200)])
    assert np.abs(ours - truth).max() < 1e-8
    half = D.mackey_glass(200, dt=1.0, h=0.05, discard=0.0)
    assert np.abs(half - truth).max() < np.abs(ours - truth).max() / 8  # 4th order (x16)


def test_mackey_glass_stays_on_the_attractor():
    x = D.mackey_glass(5000)
    assert 0.2 < x.min() and x.max() < 1.5 and 0.3 < x.std() * 2 < 1.0


def test_narma10_is_the_recurrence():
    u, y = D.narma(300, order=10, seed=3, washout=0)
    yy = np.zeros(301)
    uu = u[:, 0]
    for t in range(300):
        s = sum(yy[t - i] for i in range(10) if t - i >= 0)
        ul = uu[t - 9] if t >= 9 else 0.0
        yy[t + 1] = 0.3 * yy[t] + 0.05 * yy[t] * s + 1.5 * ul * uu[t] + 0.1
    np.testing.assert_allclose(y[:, 0], yy[1:], rtol=1e-14)
    assert 0 <= uu.min() and uu.max() <= 0.5
    u2, y2 = D.narma(100, seed=3, washout=200)
    full_u, full_y = D.narma(300, seed=3, washout=0)
    np.testing.assert_array_equal(u2, full_u[200:])
    np.testing.assert_array_equal(y2, full_y[200:])


@pytest.mark.parametrize("name,f,params", [
    ("lorenz", lambda s: [10 * (s[1] - s[0]), s[0] * (28 - s[2]) - s[1], s[0] * s[1] - 8 / 3 * s[2]], {}),
    ("rossler", lambda s: [-s[1] - s[2], s[0] + 0.2 * s[1], 0.2 + s[2] * (s[0] - 5.7)], {}),
])
def test_flows_match_scipy(name, f, params):
    dt = 0.01 if name == "lorenz" else 0.05
    ours = getattr(D, name)(101, discard=0.0, h=0.001, dt=dt)
    t = np.arange(101) * dt
    ref = solve_ivp(lambda _, s: f(s), (0, t[-1]), [1.0, 1.0, 1.0], t_eval=t, method="DOP853",
                    rtol=1e-12, atol=1e-12).y.T
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-7)


def test_henon_and_mso_by_hand():
    h = D.henon(3, discard=0, x0=(0.1, 0.2))
    np.testing.assert_allclose(h[1], [1 - 1.4 * 0.01 + 0.2, 0.3 * 0.1])
    m = D.mso(5, k=2)
    np.testing.assert_allclose(m, np.sin(0.2 * np.arange(5)) + np.sin(0.311 * np.arange(5)))


def test_forecasting_windows():
    s = np.arange(10.0)
    x, y = D.to_forecasting(s, horizon=2)
    assert x[:, 0].tolist() == list(range(8)) and y[:, 0].tolist() == list(range(2, 10))
    xtr, ytr, xte, yte = D.to_forecasting(s, test_size=3)
    assert len(xte) == 3 and xte[-1, 0] == 8 and yte[-1, 0] == 9 and len(xtr) == 6
    with pytest.raises(DataError, match="NaN"):
        D.to_forecasting([1.0, np.nan, 2.0])
    with pytest.raises(DataError, match="too short"):
        D.to_forecasting([1.0], horizon=1)


@pytest.mark.parametrize("bad", [dict(n=0), dict(tau=0.0), dict(tau=17.05), dict(h=-1.0)])
def test_mackey_glass_bad_arguments(bad):
    with pytest.raises(DataError):
        D.mackey_glass(**{"n": 10, **bad})


def test_error_metrics_against_numpy():
    rng = np.random.default_rng(0)
    d = rng.normal(size=(50, 2))
    p = d + 0.1 * rng.normal(size=(50, 2))
    rmse = np.sqrt(((p - d) ** 2).mean())
    assert M.rmse(p, d) == pytest.approx(rmse, rel=1e-12)
    assert M.nrmse(p, d) == pytest.approx(rmse / d.std(), rel=1e-12)
    assert M.r2(p, d) == pytest.approx(1 - ((p - d) ** 2).sum() / ((d - d.mean()) ** 2).sum())
    runs, truth = rng.normal(size=(5, 90)), rng.normal(size=(5, 90))
    assert M.nrmse84(runs, truth, 2.0) == pytest.approx(
        np.sqrt(((runs[:, 83] - truth[:, 83]) ** 2).mean()) / 2.0)
    with pytest.raises(DataError, match="constant"):
        M.nrmse(p[:, 0], np.ones(50))
    with pytest.raises(DataError, match="NaN"):
        M.nrmse([np.nan], [1.0])


def test_memory_capacity_of_a_delay_line_is_its_length():
    """A linear shift register y_0 = u, y_i = y_{i-1} remembers exactly M - 1 delays."""
    Mn = 12
    net = torchrc.Reservoir(1, 1, Mn, activation="identity", spectral_radius=None,
                            dtype=torch.float64)
    with torch.no_grad():
        net.weight.zero_()
        rows = net.weight[0, 1:]          # (M, P), columns [u, y_out, y_0..y_M-1]
        rows[0, 0] = 1.0
        for i in range(1, Mn):
            rows[i, 2 + i - 1] = 1.0
    mc, per = M.memory_capacity(net, n=2000, max_delay=20, washout=50)
    np.testing.assert_allclose(per[: Mn - 1].numpy(), 1.0, atol=1e-9)
    assert per[Mn:].max() < 0.02
    assert mc == pytest.approx(Mn - 1, abs=0.2)


def test_spectral_radius_metrics():
    w = torch.tensor([[0.0, 2.0], [0.5, 0.0]], dtype=torch.float64)  # eigenvalues +-1
    assert float(M.spectral_radius(w)) == pytest.approx(1.0)
    assert float(M.effective_spectral_radius(w, 0.5)) == pytest.approx(1.0)  # 0.5 +- 0.5
    with pytest.raises(ValueError, match="square"):
        M.spectral_radius(torch.zeros(2, 3))
