"""The reservoir-computing training helpers (torchrc.rc) against independent computations.

States come from the PyTorch reference of the step (``native=False``), readouts from closed
forms in numpy or from the update rules written out here, so the native kernels of the helpers
are checked against code they do not share.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

import torchrc
from torchrc import rc
from torchrc.errors import DataError, ReadoutError, ReservoirConfigError
from torchrc.readouts import BPDC, LMS, RLS, Ridge

M = 40


def _net(native=True, readout_inputs=True, **kw):
    return torchrc.Reservoir(1, 1, M, seed=3, leak_rate=0.6, bias=0.3, native=native,
                             readout_inputs=readout_inputs, dtype=torch.float64, **kw)


def _series(T=400, seed=0):
    rng = np.random.default_rng(seed)
    u = rng.uniform(-1, 1, (T, 1))
    return u, np.sin(np.cumsum(u, axis=0) * 0.3)


def _reference_features(u, readout_inputs=True, start=None):
    """[u, x] (or x) of the PyTorch reference network from zeros (or ``start`` (N,))."""
    ref = _net(native=False, readout_inputs=readout_inputs)
    ref.reset_state(1, x0=None if start is None else start.view(1, 1, -1))
    xs = []
    for t in range(len(u)):
        ref.advance(torch.as_tensor(u[t:t + 1]), encode=True)
        xs.append(ref.state.y_res[0, 0].clone())
    x = torch.stack(xs).numpy()
    return np.hstack([u, x]) if readout_inputs else x


@pytest.mark.parametrize("readout_inputs", [True, False])
def test_fit_is_ridge_on_the_reference_states_and_is_installed(readout_inputs):
    u, y = _series()
    net = _net(readout_inputs=readout_inputs)
    ro = rc.fit(net, u, y, readout=Ridge(1e-4), washout=50)
    F = _reference_features(u, readout_inputs)[50:]
    X = np.hstack([F, np.ones((len(F), 1))])
    reg = 1e-4 * np.eye(X.shape[1])
    reg[-1, -1] = 0.0
    sol = np.linalg.solve(X.T @ X + reg, X.T @ y[50:])
    np.testing.assert_allclose(ro.weight.numpy(), sol[:-1].T, rtol=1e-6, atol=1e-8)
    # installed: the network's own outputs are the readout's on the continued state
    u2, _ = _series(100, seed=1)
    feats = net.features(u2, net.run(u2))
    net.reset_state()
    net.run(u)
    out = rc.predict(net, u2)
    np.testing.assert_allclose(out.numpy(), ro(feats).numpy(), rtol=1e-9, atol=1e-10)


def test_ridge_is_insensitive_to_a_constant_offset_of_the_states():
    """Centring: an offset of 1e4 on every state changes only the bias (uncentred normal
    equations lose about 8 digits to it)."""
    rng = np.random.default_rng(0)
    x = rng.normal(size=(500, 30))
    y = x @ rng.normal(size=(30, 1)) + 0.01 * rng.normal(size=(500, 1))
    a = Ridge(1e-8).fit(x, y)
    b = Ridge(1e-8).fit(x + 1e4, y)
    np.testing.assert_allclose(b.weight.numpy(), a.weight.numpy(), rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(b(x + 1e4).numpy(), a(x).numpy(), atol=1e-8)


def _rls_by_hand(F, d, lam, delta):
    """Exponentially weighted least squares with the prior delta * lam^n ||W||^2 (Haykin)."""
    n = len(F)
    X = np.hstack([F, np.ones((n, 1))])
    w = lam ** np.arange(n - 1, -1, -1)
    A = (X * w[:, None]).T @ X + delta * lam ** n * np.eye(X.shape[1])
    return np.linalg.solve(A, (X * w[:, None]).T @ d).T


@pytest.mark.parametrize("readout_inputs", [True, False])
def test_online_trainer_rls_is_weighted_least_squares(readout_inputs):
    u, y = _series(300)
    net = _net(readout_inputs=readout_inputs)
    tr = rc.OnlineTrainer(net, RLS(forgetting=0.995, delta=1e-2))
    preds = [tr.step(torch.as_tensor(u[t]), y[t]).clone() for t in range(300)]
    F = _reference_features(u, readout_inputs)
    np.testing.assert_allclose(tr.readout.w_aug.numpy(), _rls_by_hand(F, y, 0.995, 1e-2),
                               rtol=1e-6, atol=1e-8)  # fmt: skip
    # the returned prediction is the a-priori output of the weights before that step
    W = _rls_by_hand(F[:150], y[:150], 0.995, 1e-2)
    np.testing.assert_allclose(preds[150].numpy(), W @ np.append(F[150], 1.0), rtol=1e-6,
                               atol=1e-8)  # fmt: skip


@pytest.mark.parametrize("cls", [LMS, BPDC])
def test_online_trainer_run_lms_bpdc_by_hand_washout_once(cls):
    """run(washout=w, epochs=2): w steps without updates, then two passes, each from the state
    after the washout -- the rule written out on the reference states."""
    u, y = _series(120)
    lr, eps, w = 0.05, 0.01, 20
    net = _net()
    tr = rc.OnlineTrainer(net, cls(lr, eps=eps) if cls is BPDC else cls(lr))
    tr.run(u, y, washout=w, epochs=2, progress=False)
    F = _reference_features(u)[w:]
    W = np.zeros((1, F.shape[1] + 1))
    for _ in range(2):
        for t in range(len(F)):
            x = np.append(F[t], 1.0)
            e = y[w + t] - W @ x
            g = lr / (x @ x + eps) if cls is BPDC else lr
            W += g * np.outer(e, x)
    np.testing.assert_allclose(tr.readout.w_aug.numpy(), W, rtol=1e-9, atol=1e-11)
    assert tr.steps == 2 * (120 - w)
    tr.finish()  # installed, the network continues from the trainer's state
    assert torch.equal(net.weight[0, 0, 2:], tr.readout.weight[0, 1:].to(net.weight))


def test_online_trainer_bad_input_changes_nothing():
    net = _net()
    tr = rc.OnlineTrainer(net, LMS(0.1))
    tr.step([0.3], [0.1])
    w, z = tr.readout.w_aug.clone(), tr.z.copy()
    for u, d, what in (([np.nan], [0.0], "u contains NaN"), ([0.1], [np.inf], "d contains NaN"),
                       ([0.1, 0.2], [0.0], "u must have shape")):  # fmt: skip
        with pytest.raises(DataError, match=what):
            tr.step(u, d)
    assert torch.equal(tr.readout.w_aug, w) and np.array_equal(tr.z, z)
    with pytest.raises(ReadoutError, match="online readout"):
        rc.OnlineTrainer(net, Ridge())
    with pytest.raises(ReadoutError, match="feedback"):
        rc.OnlineTrainer(_net(feedback=True), LMS())


def test_online_trainer_step_takes_every_input_form_alike():
    # tensors of the trainer's dtype go to the kernel as views; lists, numpy, float32, grad and
    # non-contiguous tensors are copied: every form gives the same numbers, inputs untouched
    u, y = _series(60)
    g = torch.tensor(u[:, 0], requires_grad=True)
    wide = torch.as_tensor(np.repeat(u, 2, axis=1))  # column 0: a strided (non-contiguous) view
    forms = {"tensor": lambda t: (torch.as_tensor(u[t]), torch.as_tensor(y[t])),
             "list": lambda t: (u[t].tolist(), y[t].tolist()),
             "numpy": lambda t: (u[t], y[t]),
             "float32": lambda t: (torch.as_tensor(u[t], dtype=torch.float32), y[t]),
             "grad": lambda t: (g[t:t + 1], torch.as_tensor(y[t])),
             "strided": lambda t: (wide[t, ::2], torch.as_tensor(y[t]))}  # fmt: skip
    out = {}
    for name, form in forms.items():
        tr = rc.OnlineTrainer(_net(), LMS(0.05))
        preds = []
        for t in range(len(u)):
            a, b = form(t)
            preds.append(tr.step(a, b).clone())
        out[name] = (torch.stack(preds), tr.readout.w_aug.clone())
    ref = out["numpy"]
    for name, (p, w) in out.items():
        tol = 1e-6 if name == "float32" else 0.0
        torch.testing.assert_close(p, ref[0], rtol=tol, atol=tol, msg=name)
        torch.testing.assert_close(w, ref[1], rtol=tol, atol=tol, msg=name)
    assert np.array_equal(g.detach().numpy(), u[:, 0])


@pytest.mark.parametrize("make, dtype, readout_inputs", [
    (lambda: LMS(0.05), torch.float64, True), (lambda: BPDC(0.2, eps=0.01), torch.float64, False),
    (lambda: RLS(forgetting=0.99, delta=1e-2), torch.float64, True),
    (lambda: RLS(forgetting=1.0, delta=1e-2), torch.float32, False),
    (lambda: LMS(0.05, bias=False), torch.float32, True)])  # fmt: skip
def test_online_trainer_step_by_address_is_the_array_route(make, dtype, readout_inputs):
    """step() passes the buffers by address (one table); run() passes them as arrays to the
    same step: the weights, the state and the predictions agree bitwise."""
    u, y = _series(80)
    u, y = torch.as_tensor(u, dtype=dtype), torch.as_tensor(y, dtype=dtype)
    tr = []
    for _ in range(2):
        net = torchrc.Reservoir(1, 1, M, seed=3, leak_rate=0.6, bias=0.3, dtype=dtype,
                                readout_inputs=readout_inputs)  # fmt: skip
        r = make()
        r.dtype = dtype
        tr.append(rc.OnlineTrainer(net, r))
    preds = [tr[0].step(u[t], y[t]).clone() for t in range(40)]
    for t in range(40, 80):  # also buffers reached through the copy route
        preds.append(tr[0].step(u[t].numpy(), y[t].tolist()).clone())
    tr[1].run(u, y, chunk=7)
    assert torch.equal(tr[0].readout.w_aug, tr[1].readout.w_aug)
    assert np.array_equal(tr[0].z, tr[1].z)
    assert torch.equal(preds[-1], tr[1].prediction)
    if isinstance(tr[0].readout, RLS):
        assert torch.equal(tr[0].readout.P, tr[1].readout.P)


def test_online_trainer_step_reads_odd_tensors_correctly():
    """A negated view (a conjugate's imaginary part), a (1, 1) tensor, a sparse one and
    wrong sizes: read right or refused, never misread."""
    u, y = _series(10)
    ref, tr = rc.OnlineTrainer(_net(), LMS(0.05)), rc.OnlineTrainer(_net(), LMS(0.05))
    for t in range(10):
        ref.step(u[t], y[t])
        neg = torch.tensor(-1j * u[t, 0], dtype=torch.complex128).reshape(1).conj().imag
        assert neg.is_neg() and neg.item() == u[t, 0]
        tr.step(neg, torch.as_tensor(y[t]).reshape(1, 1))
    assert torch.equal(ref.readout.w_aug, tr.readout.w_aug)
    sparse = torch.tensor([0.5], dtype=torch.float64).to_sparse()
    w = tr.readout.w_aug.clone()
    with pytest.raises(DataError, match="u must have shape"):
        tr.step(torch.zeros(2, dtype=torch.float64), torch.zeros(1, dtype=torch.float64))
    with pytest.raises(DataError, match="d must have shape"):
        tr.step(torch.zeros(1, dtype=torch.float64), torch.zeros(3, dtype=torch.float64))
    with pytest.raises(DataError, match="d contains NaN"):
        tr.step(torch.zeros(1, dtype=torch.float64), torch.full((1,), np.nan, dtype=torch.float64))
    assert torch.equal(tr.readout.w_aug, w)
    tr.step(sparse, torch.zeros(1, dtype=torch.float64))  # copied through its dense values
    ref.step([0.5], [0.0])
    assert torch.equal(ref.readout.w_aug, tr.readout.w_aug)


@pytest.mark.parametrize("u, y, washout, match", [
    (np.full((50, 1), np.nan), np.zeros((50, 1)), 0, "u contains NaN or inf"),
    (np.zeros((50, 1)), np.r_[np.zeros((49, 1)), [[np.inf]]], 0, r"y contains NaN or inf \(first at step 49\)"),
    (np.zeros((50, 2)), np.zeros((50, 1)), 0, "u must have 1 columns"),
    (np.zeros((50, 1)), np.zeros((40, 1)), 0, "u has 50 steps but y has 40"),
    (np.zeros((50, 1)), np.zeros((50, 1)), 50, "washout=50 leaves nothing"),
    (np.zeros((50, 1, 1)), np.zeros((50, 1)), 0, "u must be a series"),
])  # fmt: skip
def test_fit_bad_input_names_the_problem(u, y, washout, match):
    with pytest.raises(DataError, match=match):
        rc.fit(_net(), u, y, washout=washout)
    with pytest.raises(DataError, match=match):
        rc.OnlineTrainer(_net(), LMS()).run(u, y, washout=washout)


def test_singular_ridge_and_bad_radius_raise():
    u = np.zeros((60, 1))  # constant states: singular without regularisation
    with pytest.raises(ReadoutError, match="singular"):
        rc.fit(_net(), u, np.zeros((60, 1)), readout=Ridge(0.0))
    for sr in (0.0, float("inf"), float("nan")):
        with pytest.raises(ReservoirConfigError, match="spectral_radius"):
            _net(spectral_radius=sr)


def test_progress_bar_and_tensorboard(tmp_path, capsys):
    pytest.importorskip("tensorboard")
    u, y = _series(200)
    net = _net()
    rc.fit(net, u, y, washout=10, progress=True, chunk=50, log_dir=tmp_path / "fit")
    tr = rc.OnlineTrainer(net, LMS(0.01))
    tr.run(u, y, washout=10, progress=True, log_dir=tmp_path / "online", log_every=50)
    assert "reservoir states" in capsys.readouterr().err
    for sub in ("fit", "online"):
        assert list((tmp_path / sub).glob("events.out.tfevents.*"))
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    ea = EventAccumulator(str(tmp_path / "online"))
    ea.Reload()
    steps = [e.step for e in ea.Scalars("online/mse")]
    assert steps == [50, 100, 150, 190]


def test_collect_in_chunks_is_one_run():
    u, _ = _series(230)
    a = rc.collect(_net(), u, reset=True, chunk=1000)
    b = rc.collect(_net(), u, reset=True, chunk=37)
    torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_online_trainer_copies_have_their_own_buffers():
    """The kernel reads the trainer's buffers by address: a deepcopy or a pickled copy steps
    on its own network, readout and state, exactly as the original does, and leaves the
    original alone."""
    import copy
    import pickle

    u, y = _series(40)
    tr = rc.OnlineTrainer(_net(), RLS(forgetting=0.99, delta=1e-2))
    for t in range(20):
        tr.step(u[t], y[t])
    copies = [copy.deepcopy(tr), pickle.loads(pickle.dumps(tr))]
    w0, z0 = tr.readout.w_aug.clone(), tr.z.copy()
    for c in copies:
        assert c.readout is not tr.readout and c.steps == 20 and np.array_equal(c.z, z0)
        for t in range(20, 40):
            c.step(u[t], y[t])
    assert torch.equal(tr.readout.w_aug, w0) and np.array_equal(tr.z, z0)
    for t in range(20, 40):
        tr.step(u[t], y[t])
    for c in copies:
        assert torch.equal(c.readout.w_aug, tr.readout.w_aug) and np.array_equal(c.z, tr.z)
        assert torch.equal(c.prediction, tr.prediction) and torch.equal(c.readout.P, tr.readout.P)
