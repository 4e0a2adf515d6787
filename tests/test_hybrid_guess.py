"""The native MLP guess (torchrc.hybrid.guess) equals the model's torch forward."""

import numpy as np
import pytest
import torch
from torchrc.baselines.mlp import MLPIK

import torchrc
from torchrc.hybrid import HybridIK
from torchrc.hybrid.guess import MLPGuess, native_guess


def mlp(activation: str, dtype=torch.float64, seed: int = 0) -> MLPIK:
    m = MLPIK(hidden=(32, 17), activation=activation, seed=seed)
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():        # non-trivial normalisation, as after training
        for b in (m.u_mean, m.q_mean):
            b.copy_(0.3 * torch.randn(b.shape, generator=g))
        for b in (m.u_std, m.q_std):
            b.copy_(0.5 + torch.rand(b.shape, generator=g))
    return m.to(dtype).eval()


def torch_guess(m, x, d):
    u = torch.cat([torch.as_tensor(d).reshape(6), torch.as_tensor(x).reshape(6)])[None]
    with torch.no_grad():
        return m.predict_u(u.to(m.dtype))[0].double()


def queries(n: int, seed: int = 1):
    g = torch.Generator().manual_seed(seed)
    return [(0.4 * torch.randn(2, 3, generator=g, dtype=torch.float64),
             0.1 * torch.randn(2, 3, generator=g, dtype=torch.float64)) for _ in range(n)]


@pytest.mark.parametrize("activation", ["tanh", "relu", "gelu", "silu"])
def test_native_forward_equals_torch_float64(activation):
    m = mlp(activation)
    g = native_guess(m)
    assert isinstance(g, MLPGuess)
    for x, d in queries(5):
        q = torch.from_numpy(g(x.numpy(), d.numpy()))
        assert (q - torch_guess(m, x, d)).abs().max() <= 1e-12


def test_native_forward_float32_close_and_live():
    m = mlp("silu", torch.float32)
    g = native_guess(m)
    for x, d in queries(5):
        ref = torch_guess(m, x, d)
        assert torch.allclose(torch.from_numpy(g(x.numpy(), d.numpy())), ref, rtol=1e-5,
                              atol=1e-5)
    x, d = queries(1, seed=3)[0]
    before = g(x.numpy(), d.numpy()).copy()
    with torch.no_grad():                       # in place: read through the live views
        m.net[2].weight.mul_(1.5)
    after = g(x.numpy(), d.numpy())
    assert np.abs(after - before).max() > 1e-3
    assert torch.allclose(torch.from_numpy(after), torch_guess(m, x, d), rtol=1e-5, atol=1e-5)
    m.double()                                   # new storage and dtype: re-read
    assert (torch.from_numpy(g(x.numpy(), d.numpy())) - torch_guess(m, x, d)).abs().max() \
        <= 1e-12


def test_native_forward_errors():
    m = mlp("tanh")
    g = native_guess(m)
    x, d = queries(1)[0]
    bad = x.clone()
    bad[1, 2] = float("nan")
    with pytest.raises(ValueError, match="targets contains NaN or inf"):
        g(bad.numpy(), d.numpy())
    bad = d.clone()
    bad[0, 0] = float("inf")
    with pytest.raises(ValueError, match="offsets contains NaN or inf"):
        g(x.numpy(), bad.numpy())
    with torch.no_grad():
        m.net[0].bias[3] = float("nan")
    with pytest.raises(FloatingPointError):
        g(x.numpy(), d.numpy())


def test_no_native_forward_for_others():
    class Own(MLPIK):
        def forward(self, u):
            return super().forward(u) + 1.0

    assert native_guess(Own(hidden=(4,))) is None
    assert native_guess(object()) is None


def test_hybrid_solve_and_step_with_native_guess_equal_torch_guess(monkeypatch):
    """HybridIK(mlp).solve / .step (native guess) = the same with the torch forward."""
    rb = torchrc.load_robot("asimo")
    m = mlp("silu")
    with torch.no_grad():       # a guess near the default posture: targets it can reach
        m.q_mean.copy_(torch.zeros(rb.dof))
        m.q_std.fill_(0.01)
    q_def = torchrc.WholeBodyController(rb).default_posture
    d = torch.tensor([[0.05, 0, 0], [0.05, 0, 0]], dtype=torch.float64)
    xs = [rb.tool_tips(q_def + 0.1 * torch.randn(rb.dof, generator=torch.Generator()
                                                 .manual_seed(k), dtype=torch.float64), d)
          for k in range(4)]
    nat, ref = HybridIK(m, rb, steps=10, tol=1e-6), HybridIK(m, rb, steps=10, tol=1e-6)
    monkeypatch.setattr(ref, "_native_start", lambda: None)   # the torch forward
    for x in xs:
        a, b = nat.solve(x, d), ref.solve(x, d)
        assert (a - b).abs().max() <= 1e-9 and torch.equal(nat.last_steps, ref.last_steps)
        assert (nat.last_residual - ref.last_residual).abs().max() <= 1e-12
    for x in xs:
        a, b = nat.step(x, d), ref.step(x, d)
        assert (a - b).abs().max() <= 1e-9 and torch.equal(nat.last_steps, ref.last_steps)
    with pytest.raises(ValueError, match="targets contains NaN or inf"):
        nat.solve(torch.full((2, 3), float("nan"), dtype=torch.float64), d)


def test_fused_guess_and_refinement_equal_the_two_calls(monkeypatch):
    """``MLPGuess.refine_one`` (the guess and the refinement in one native call, what
    ``HybridIK`` uses) = the guess, then the one-query refinement; its errors are named."""
    rb = torchrc.load_robot("asimo")
    m = mlp("tanh")
    with torch.no_grad():
        m.q_mean.copy_(torchrc.WholeBodyController(rb).default_posture.double())
        m.q_std.fill_(0.05)
    g = native_guess(m)
    fused, split = HybridIK(m, rb, steps=8, tol=1e-6), HybridIK(m, rb, steps=8, tol=1e-6)
    monkeypatch.setattr(split, "_native_start", lambda: (lambda x, d: g(x, d)))  # no refine_one
    d = torch.tensor([[0.05, 0, 0], [0.02, 0.01, 0]], dtype=torch.float64)
    for k, (x, _) in enumerate(queries(4, seed=5)):
        x = rb.tool_tips(fused.controller.default_posture + 0.05 * k, d) + 0.01 * x
        a, b = fused.solve(x, d), split.solve(x, d)
        assert torch.equal(a, b) and torch.equal(fused.last_steps, split.last_steps)
        # float64 tensors go by address (refine_one_ptr), numpy inputs as arrays (refine_one)
        assert torch.equal(fused.solve(x.numpy(), d.numpy()), a)
        a, b = fused.step(x, d), split.step(x, d)        # with the last solution as a candidate
        assert torch.equal(a, b) and torch.equal(fused.last_residual, split.last_residual)
    bad = d.clone()
    bad[1, 1] = float("inf")
    for cast in (lambda v: v, lambda v: v.numpy()):
        with pytest.raises(ValueError, match="offsets contains NaN or inf"):
            fused.solve(cast(x), cast(bad))
        with pytest.raises(ValueError, match="targets contains NaN or inf"):
            fused.solve(cast(bad), cast(d))
    with torch.no_grad():
        m.net[2].weight[0, 0] = float("nan")
    with pytest.raises(FloatingPointError):
        fused.step(x, d)


def test_a_pickled_hybrid_with_a_native_guess_answers_the_same():
    """The guess's address table and compiled entries stay behind (they do not pickle); the
    copy reads its own model."""
    import pickle

    rb = torchrc.load_robot("asimo")
    hy = HybridIK(mlp("tanh"), rb, steps=10, tol=1e-6)
    (x, d), (x2, d2) = queries(2)
    want = hy.solve(x, d)
    twin = pickle.loads(pickle.dumps(hy))
    assert torch.equal(twin.solve(x, d), want)
    with torch.no_grad():                      # the copy's own weights are read, live
        twin.model.net[0].bias.add_(0.5)
    assert not torch.equal(twin.solve(x2, d2), hy.solve(x2, d2))
