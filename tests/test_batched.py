"""Issue 7, speed without changed results: batched networks = each trained alone, the compiled
kernel (torchrc.reservoir.native) = the PyTorch path, and both = the implementation before the speed-up.

Every exactness test runs in float64: the kernel and PyTorch differ only in float rounding
(summation order, FMA contraction, libm vs SLEEF ``exp``), so after a few hundred learning steps
the relative differences are ~1e-15; the tolerances below (1e-10) leave room for that and nothing
else (a wrong learning rate, constant or ordering shows up as >1e-8).
"""

import copy

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from reservoir_task import needs_native, task  # tests/reservoir_task.py

from torchrc.reservoir.network import Reservoir
from torchrc.reservoir.online import make_learners, run_epoch, train_online

F64 = torch.float64
TOL = {"rtol": 1e-10, "atol": 1e-12}


def learned(res):
    return {n: getattr(res, n).detach().clone() for n in ("weight", "gain", "bias")}


# -------------------------------------------------------------- results unchanged (issue 7)
# Recorded with the implementation before issue 7 (commit 9dd41c0: dense bmm step, optimizers
# stepped after every sample), float64, one thread:
#   small: Reservoir.paper(4, 3, 20, seed=0, sparseness={"output_output": 0.3}), task(), 2 epochs
#   table: Reservoir.paper(seed=1) (Table I size), task(T=64, R=12, O=15), 2 epochs
REFERENCE = {
    "small": {
        "w_sq": 2.2122937052444662,
        "w_abs": 3.3208001255753867,
        "gain_sq": 107.20848423182052,
        "bias_sq": 85.77458331786525,
        "w00": [-0.11740030019908096, 0.0026565381098929463, 0.13253398631931476],
        "rms": [0.43382203278689985, 0.36245237502501076, 0.32705175126775626,
                0.3135580396007894, 0.30761646663885367, 0.30429572375435515,
                0.30151610291057634, 0.30239460868891327, 0.30130284269431873,
                0.3006763725658858, 0.30031647078095464, 0.300109634738924],
    },
    "table": {
        "w_sq": 6.014094436739317,
        "w_abs": 84.26418534922716,
        "gain_sq": 3389.058485696762,
        "bias_sq": 2390.8797599653417,
        "w00": [-0.10088038540911184, 0.02643531998674455, -0.03962574055139997],
        "rms": [0.49821483266545846, 0.4426116978530147, 0.4216819260904563,
                0.40826538654394073, 0.3994328603655656, 0.3942558642784244,
                0.39115472629357056, 0.3912833593101758, 0.38958074264367554,
                0.38860472866251, 0.3880445660169529, 0.38772279543981597],
    },
}  # fmt: skip


def reference_run(name, use_native):
    if name == "small":
        res = Reservoir.paper(4, 3, 20, seed=0, sparseness={"output_output": 0.3}, dtype=F64,
                        native=use_native)  # fmt: skip
        u, d = task()
    else:
        res = Reservoir.paper(seed=1, dtype=F64, native=use_native)
        u, d = task(T=64, R=12, O=15)
    return res, train_online(res, u, d, epochs=2)


@pytest.mark.parametrize("use_native", [False, pytest.param(True, marks=needs_native)])
@pytest.mark.parametrize("name", ["small", "table"])
def test_same_seed_same_weights_as_before_the_speed_up(name, use_native):
    res, curve = reference_run(name, use_native)
    ref = REFERENCE[name]
    O = res.n_outputs
    w = res.weight[:, :O]
    got = {
        "w_sq": w.square().sum().item(),
        "w_abs": w.abs().sum().item(),
        "gain_sq": res.gain.square().sum().item(),
        "bias_sq": res.bias.square().sum().item(),
    }
    for key, val in got.items():
        assert val == pytest.approx(ref[key], rel=1e-10), key
    torch.testing.assert_close(res.weight[0, 0, :3], torch.tensor(ref["w00"], dtype=F64), **TOL)
    torch.testing.assert_close(curve.rms_cycles.flatten(), torch.tensor(ref["rms"], dtype=F64),
                               **TOL)  # fmt: skip


# -------------------------------------------------------------- kernel = PyTorch path
@needs_native
@pytest.mark.parametrize("feedback", [0.0, 0.3])
def test_fused_epochs_equal_the_per_step_loop(feedback):
    """Compiled cycles vs the per-step PyTorch loop: weights, curves, and the optimizer and
    scheduler bookkeeping (lr exactly equal: the same float products)."""
    u, d = task(T=40, R=5, O=4)
    runs = []
    for use_native in (True, False):
        res = Reservoir.paper(5, 4, 30, seed=2, sparseness={"output_output": feedback}, dtype=F64,
                        native=use_native)  # fmt: skip
        total = 3 * 2 * 40
        bpdc, ip, scheds = make_learners(res, total)
        rms = [run_epoch(res, u, d, bpdc, ip, scheds, learn_cycles=2) for _ in range(3)]
        runs.append((res, torch.stack(rms), bpdc, ip, scheds))
    (a, ra, ba, ia, sa), (b, rb, bb, ib, sb) = runs
    for name, t in learned(a).items():
        torch.testing.assert_close(t, getattr(b, name), **TOL, msg=name)
    torch.testing.assert_close(ra, rb, **TOL)
    assert ba.param_groups[0]["lr"] == bb.param_groups[0]["lr"]
    assert ia.param_groups[0]["lr"] == ib.param_groups[0]["lr"]
    assert [s.last_epoch for s in sa] == [s.last_epoch for s in sb] == [240, 240]
    assert [s.get_last_lr() for s in sa] == [s.get_last_lr() for s in sb]
    assert ba.state[a.weight]["step"] == bb.state[b.weight]["step"] == 240
    assert ia.state[a.gain]["step"] == ib.state[b.gain]["step"] == 240
    # the state carries on identically, and a stale trace cannot be applied again
    torch.testing.assert_close(a.x, b.x, **TOL)
    torch.testing.assert_close(a.last_step.err, b.last_step.err, **TOL)
    with pytest.raises(RuntimeError, match="twice"):
        ba.step()
    torch.testing.assert_close(a.step(u[0]), b.step(u[0]), **TOL)


@needs_native
@pytest.mark.parametrize("K,B", [(1, 1), (1, 5), (3, 1), (3, 4)])
def test_kernel_step_equals_pytorch_step(K, B):
    kw = {"n_inputs": 4, "n_outputs": 3, "n_reservoir": 50, "dtype": F64}
    fast = Reservoir.paper(seeds=list(range(K)), **kw)
    slow = Reservoir.paper(seeds=list(range(K)), native=False, **kw)
    for res in (fast, slow):
        res.gain.uniform_(0.5, 2.0, generator=torch.Generator().manual_seed(1))
        res.set_input_encoding(centre=0.1, scale=torch.tensor([1.0, 2.0, 0.5, 1.5]))
        res.reset_state(B, generator=torch.Generator().manual_seed(3))
    assert fast.fused_plan() is not None and slow.fused_plan() is None
    u = torch.rand(6, B, 4, dtype=F64, generator=torch.Generator().manual_seed(4))
    torch.testing.assert_close(fast(u), slow(u), **TOL)
    uk = torch.rand(K, B, 4, dtype=F64)  # per-network inputs
    d = torch.rand(K, B, 3, dtype=F64)
    torch.testing.assert_close(fast.step(uk, target=d), slow.step(uk, target=d), **TOL)
    for name in ("pre", "out", "x_res", "y_res", "err", "err_prev"):
        torch.testing.assert_close(getattr(fast.last_step, name), getattr(slow.last_step, name),
                                   **TOL, msg=name)  # fmt: skip
    torch.testing.assert_close(fast.x, slow.x, **TOL)
    torch.testing.assert_close(fast.y, slow.y, **TOL)
    targets = torch.rand(5, 2, 3, dtype=F64)
    offsets = torch.zeros(2, 3)
    if K == 1:  # predict needs the 12 inputs of the paper's network
        big, ref = Reservoir.paper(n_reservoir=40, dtype=F64), Reservoir.paper(n_reservoir=40, dtype=F64,
                                                                   native=False)  # fmt: skip
        torch.testing.assert_close(big.predict(targets, offsets), ref.predict(targets, offsets),
                                   **TOL)  # fmt: skip


@needs_native
def test_generic_step_after_kernel_step_and_back():
    """Mixing paths (e.g. ``native`` toggled, optimizers stepped by hand) keeps one state."""
    u, d = task(T=10, R=4, O=3)
    a = Reservoir.paper(4, 3, 20, seed=0, dtype=F64)
    b = Reservoir.paper(4, 3, 20, seed=0, dtype=F64, native=False)
    oa, ob = make_learners(a, 10), make_learners(b, 10)
    for t in range(10):
        a.native = t % 3 != 0
        for res, (bpdc, ip, _) in ((a, oa), (b, ob)):
            res.step(u[t], target=d[t])
            bpdc.step()
            ip.step()
    for name, t in learned(a).items():
        torch.testing.assert_close(t, getattr(b, name), **TOL, msg=name)


@needs_native
def test_in_place_edits_rebuild_the_sparse_layout():
    """Writing the fixed rows or the mask in place (not through BPDC) invalidates the CSR."""
    a = Reservoir.paper(4, 3, 30, seed=0, dtype=F64)
    b = Reservoir.paper(4, 3, 30, seed=0, dtype=F64, native=False)
    u = torch.rand(8, 4, dtype=F64)
    for edit in (
        lambda r: r.w_res.mul_(1.7),  # e.g. a spectral-radius sweep
        lambda r: r.mask_res[:, :, :4].fill_(False),
        lambda r: r.weight[:, 3:, :4].mul_(r.mask_res[:, :, :4]),
        lambda r: r.load_state_dict(Reservoir.paper(4, 3, 30, seed=5, dtype=F64).state_dict()),
    ):
        for r in (a, b):
            edit(r)
            r.reset_state(1, generator=torch.Generator().manual_seed(0))
        torch.testing.assert_close(a(u), b(u), **TOL)


@needs_native
def test_bad_input_in_the_kernel_leaves_the_state_alone():
    res = Reservoir.paper(seed=0, n_reservoir=20, dtype=F64)
    res.reset_state(1)
    x, trace = res.x.clone(), res.last_step
    with pytest.raises(ValueError, match="NaN"):
        res.step(torch.tensor([0.0] * 11 + [float("nan")]))
    assert torch.equal(res.x, x) and res.last_step is trace
    res2 = copy.deepcopy(res)  # the kernel plan (raw pointers) is not copied; the copy makes its own
    torch.testing.assert_close(res2.step(torch.zeros(12)), res.step(torch.zeros(12)), **TOL)


@needs_native
def test_threads_split_networks_without_changing_results():
    u, d = task(T=30, R=4, O=3)
    kw = {"n_inputs": 4, "n_outputs": 3, "n_reservoir": 25, "dtype": F64}
    runs = []
    threads = torch.get_num_threads()
    try:
        for n in (1, 3):
            torch.manual_seed(0)
            torch.set_num_threads(n)
            res = Reservoir.paper(seeds=[0, 1, 2, 3, 4], **kw)
            c = train_online(res, u, d, epochs=2)
            res.reset_state(2, generator=torch.Generator().manual_seed(0))
            runs.append((learned(res), c.rms_cycles, res(torch.rand(3, 2, 4, dtype=F64))))
    finally:
        torch.set_num_threads(threads)
    (la, ca, qa), (lb, cb, qb) = runs
    for name in la:
        assert torch.equal(la[name], lb[name]), name
    assert torch.equal(ca, cb) and torch.equal(qa, qb)


# -------------------------------------------------------------- batched = each alone
@pytest.mark.parametrize("use_native", [False, pytest.param(True, marks=needs_native)])
def test_batched_grid_equals_each_network_trained_alone(use_native):
    """K networks with different seeds *and* per-network IP mu, BPDC eps and lr scales, trained
    in one batched run, each equal the same seed trained alone with its own scalars."""
    u, d = task(T=32, R=4, O=3)
    seeds = [0, 1, 2, 3]
    mu, eps = [0.1, 0.2, 0.1, 0.3], [0.002, 0.002, 0.01, 0.002]
    sb, si = [1.0, 0.5, 2.0, 1.0], [1.0, 1.0, 0.25, 3.0]
    bpdc_lr, ip_lr = (0.25, 0.001), (0.025, 0.0001)
    kw = {"n_inputs": 4, "n_outputs": 3, "n_reservoir": 30, "dtype": F64, "native": use_native,
          "sparseness": {"output_output": 0.2}}  # fmt: skip
    stacked = Reservoir.paper(seeds=seeds, **kw)
    curve = train_online(stacked, u, d, epochs=3, mu=mu, eps=eps, bpdc_scale=sb, ip_scale=si)
    assert curve.rms_cycles.shape == (3, 6, 4)
    for k, s in enumerate(seeds):
        alone = Reservoir.paper(seed=s, **kw)
        c = train_online(alone, u, d, epochs=3, mu=mu[k], eps=eps[k],
                         bpdc_lr=(bpdc_lr[0] * sb[k], bpdc_lr[1] * sb[k]),
                         ip_lr=(ip_lr[0] * si[k], ip_lr[1] * si[k]))  # fmt: skip
        torch.testing.assert_close(curve.rms_cycles[..., k], c.rms_cycles, **TOL)
        for name, t in learned(alone).items():
            torch.testing.assert_close(getattr(stacked, name)[k], t[0], **TOL, msg=name)
        torch.testing.assert_close(stacked.select(k).weight, alone.weight, **TOL)


@pytest.mark.slow
def test_batched_table_one_networks_equal_each_alone():
    """Table I size, the paper's schedule shape (1 washout + 5 learning cycles), 3 seeds."""
    u, d = task(T=64, R=12, O=15)
    stacked = Reservoir.paper(seeds=[4, 5, 6], dtype=F64)
    train_online(stacked, u, d, epochs=1)
    for k, s in enumerate([4, 5, 6]):
        alone = Reservoir.paper(seed=s, dtype=F64)
        train_online(alone, u, d, epochs=1)
        for name, t in learned(alone).items():
            torch.testing.assert_close(getattr(stacked, name)[k], t[0], **TOL, msg=name)


def test_per_network_hyperparameters_are_validated_and_saved():
    res = Reservoir.paper(3, 2, 10, seeds=[0, 1])
    bpdc, ip, scheds = make_learners(res, 10, eps=[0.002, 0.003], mu=[0.1, 0.2],
                                     bpdc_scale=[1.0, 0.5], ip_scale=[2.0, 1.0])  # fmt: skip
    assert bpdc.param_groups[0]["eps"] == (0.002, 0.003)
    assert ip.param_groups[0]["mu"] == (0.1, 0.2) and ip.param_groups[0]["lr_scale"] == (2.0, 1.0)
    sd = ip.state_dict()
    ip2 = make_learners(res, 10)[1]
    ip2.load_state_dict(sd)
    assert ip2.per_network() == ([2.0, 1.0], [0.1, 0.2])
    with pytest.raises(ValueError, match="one value per network"):
        make_learners(res, 10, mu=[0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="mu"):
        make_learners(res, 10, mu=[0.1, 1.5])
    with pytest.raises(ValueError, match="eps"):
        make_learners(res, 10, eps=[0.002, 0.0])
    with pytest.raises(ValueError, match="lr_scale"):
        make_learners(res, 10, bpdc_scale=[1.0, -1.0])


@needs_native
@settings(max_examples=20, deadline=None)
@given(
    R=st.integers(1, 5),
    O=st.integers(1, 4),
    M=st.integers(1, 12),
    K=st.integers(1, 3),
    B=st.sampled_from([1, 3, 8, 17]),
    p=st.lists(st.sampled_from([0.0, 0.3, 1.0]), min_size=6, max_size=6),
    seed=st.integers(0, 2**31 - 1),
)
def test_kernel_equals_pytorch_for_any_config(R, O, M, K, B, p, seed):
    """Edge cases of the layout (empty rows, no feedback, tiles of 8 states and a remainder)."""
    from torchrc.reservoir.network import CONNECTIONS

    kw = {"sparseness": dict(zip(CONNECTIONS, p)), "init_range": {c: 0.7 for c in CONNECTIONS},
          "seeds": [seed + k for k in range(K)], "dtype": F64}  # fmt: skip
    fast, slow = Reservoir.paper(R, O, M, **kw), Reservoir.paper(R, O, M, native=False, **kw)
    g = torch.Generator().manual_seed(seed)
    u = torch.rand(5, B, R, dtype=F64, generator=g) * 2 - 1
    for res in (fast, slow):
        res.reset_state(B, generator=torch.Generator().manual_seed(1))
    torch.testing.assert_close(fast(u), slow(u), **TOL)
    d = torch.rand(8, O, dtype=F64, generator=g)
    for res in (fast, slow):
        bpdc, ip, scheds = make_learners(res, 16)
        run_epoch(res, u[:, 0].repeat(2, 1)[:8], d, bpdc, ip, scheds, learn_cycles=2)
    for name, t in learned(fast).items():
        torch.testing.assert_close(t, getattr(slow, name), **TOL, msg=name)
