"""``Reservoir.step(u, target=d, learn=(bpdc, ip))`` -- the step and the optimizers' updates in
one native call -- equals the three calls ``net.step(u, target=d); bpdc.step(); ip.step()``
bitwise, the PyTorch reference (``native=False``) to 1e-12 in float64 and the equations
written out; every case outside the one-call route (hooks, other optimizers, batches, no target)
gives the three calls' results and errors."""

import pytest
import torch
from reservoir_task import needs_native, task  # tests/reservoir_task.py
from torch.optim.optimizer import register_optimizer_step_pre_hook

from torchrc.optim import BPDC, IntrinsicPlasticity
from torchrc.reservoir.network import Reservoir

F64 = torch.float64
TOL = {"rtol": 1e-12, "atol": 1e-12}

CASES = {  # name: (Reservoir kwargs, BPDC kwargs, IP kwargs)
    "table-I": ({"n_inputs": 12, "n_outputs": 15, "n_reservoir": 100, "seed": 1}, {}, {}),
    "feedback": ({"n_inputs": 4, "n_outputs": 3, "n_reservoir": 20, "seed": 0,
                  "sparseness": {"output_output": 0.3}}, {}, {}),
    "stacked": ({"n_inputs": 4, "n_outputs": 3, "n_reservoir": 20, "seeds": [3, 4]},
                {"eps": [0.002, 0.01], "lr_scale": [1.0, 0.5]},
                {"mu": [0.1, 0.2], "lr_scale": [1.0, 2.0]}),
}


def run(name, mode, steps=25, dtype=F64, which=("bpdc", "ip")):
    """mode "one": learn=; "three": the separate calls (native); "torch": separate, native=False.
    lr decays every step (a scheduler's new lr must reach the next call)."""
    kw, bkw, ikw = CASES[name]
    net = Reservoir.paper(dtype=dtype, native=mode != "torch", **kw)
    opts = {"bpdc": BPDC(net, lr=0.05, **bkw), "ip": IntrinsicPlasticity(net, lr=0.002, **ikw)}
    learn = tuple(opts[k] for k in which)
    scheds = [torch.optim.lr_scheduler.ExponentialLR(o, 0.97) for o in learn]
    u, d = task(T=steps, R=net.n_inputs, O=net.n_outputs)
    u, d = u.to(dtype), d.to(dtype)
    net.reset_state(generator=torch.Generator().manual_seed(7))
    outs = []
    for t in range(steps):
        if t == 5:  # a step without a target: BPDC has no e(k) for the next step
            outs.append(net.step(u[t]))
            continue
        if mode == "one":
            outs.append(net.step(u[t], target=d[t], learn=learn))
        else:
            outs.append(net.step(u[t], target=d[t]))
            for o in learn:
                o.step()
        for s in scheds:
            s.step()
    return net, learn, torch.stack(outs)


def same_state(a, b, exact):
    (na, la, oa), (nb, lb, ob) = a, b
    check = (lambda x, y: torch.equal(x, y)) if exact else \
        (lambda x, y: torch.testing.assert_close(x, y, **TOL) is None)
    assert check(oa, ob)
    for attr in ("weight", "gain", "bias"):
        assert check(getattr(na, attr), getattr(nb, attr))
    assert check(na.state.x_out, nb.state.x_out) and check(na.state.y_res, nb.state.y_res)
    assert check(na.last_step.err, nb.last_step.err)
    for oa_, ob_ in zip(la, lb):  # the same updates counted, the same schedules
        (sa,), (sb,) = oa_.state.values(), ob_.state.values()
        assert sa["step"] == sb["step"]
        assert oa_.param_groups[0]["lr"] == ob_.param_groups[0]["lr"]


@needs_native
@pytest.mark.parametrize("name", list(CASES))
@pytest.mark.parametrize("which", [("bpdc", "ip"), ("bpdc",), ("ip",)])
def test_one_call_equals_the_three_calls_and_the_torch_reference(name, which):
    one = run(name, "one", which=which)
    assert one[0].last_step.result is not None  # the native route ran
    same_state(one, run(name, "three", which=which), exact=True)
    same_state(one, run(name, "torch", which=which), exact=False)


@needs_native
def test_one_call_float32_equals_the_three_calls_bitwise():
    same_state(run("table-I", "one", dtype=torch.float32),
               run("table-I", "three", dtype=torch.float32), exact=True)


@needs_native
def test_one_call_by_hand():
    """One step + BPDC + IP against the equations written out (batch 1, no feedback)."""
    net = Reservoir.paper(4, 3, 20, seed=5, dtype=F64)
    bpdc, ip = BPDC(net, lr=0.1, eps=0.002), IntrinsicPlasticity(net, lr=0.01, mu=0.2)
    net.reset_state(generator=torch.Generator().manual_seed(1))
    st = net.state
    x0, y0 = st.x_out[0, 0].clone(), st.y_res[0, 0].clone()
    w0, a0, b0 = net.weight[0].clone(), net.gain[0].clone(), net.bias[0].clone()
    u = torch.tensor([0.2, 0.1, -0.1, 0.3], dtype=F64)
    d = torch.tensor([0.1, -0.2, 0.3], dtype=F64)
    out = net.step(u, target=d, learn=(bpdc, ip))
    z = torch.cat([(u - net.input_centre) / net.input_scale, x0, y0])  # eq. (2)'s z(k)
    s = w0 @ z
    torch.testing.assert_close(out, s[:3], **TOL)
    x = s[3:]
    y = 1 / (1 + torch.exp(-(a0 * x + b0)))  # eq. (4)
    torch.testing.assert_close(net.state.y_res[0, 0], y, **TOL)
    e = s[:3] - d
    m = net.mask[0, :3].to(F64)
    norm = (z * z * m.any(0).to(F64)).sum() + 0.002
    torch.testing.assert_close(net.weight[0, :3], (w0[:3] - 0.1 * torch.outer(e, z) / norm) * m,
                               **TOL)
    assert net.weight[0, 3:].equal(w0[3:])  # the fixed rows untouched
    db = 0.01 * (1 - (2 + 1 / 0.2) * y + y * y / 0.2)
    torch.testing.assert_close(net.bias[0], b0 + db, **TOL)
    torch.testing.assert_close(net.gain[0], a0 + 0.01 / a0 + x * db, **TOL)


def pair(**kw):
    net = Reservoir.paper(4, 3, 20, seed=5, dtype=F64, **kw)
    net.reset_state(generator=torch.Generator().manual_seed(1))
    return net, BPDC(net, lr=0.1), IntrinsicPlasticity(net, lr=0.01)


U = torch.tensor([0.2, 0.1, -0.1, 0.3], dtype=F64)
D = torch.tensor([0.1, -0.2, 0.3], dtype=F64)


@needs_native
def test_one_call_bad_input_leaves_everything_untouched():
    net, bpdc, ip = pair()
    net.step(U, target=D, learn=(bpdc, ip))
    w, a, x = net.weight.clone(), net.gain.clone(), net.state.x_out.clone()
    for u, d, what in ((U.clone().fill_(float("nan")), D, "u"),
                       (U, D.clone().fill_(float("inf")), "target")):
        with pytest.raises(ValueError, match=f"{what} contains NaN or inf"):
            net.step(u, target=d, learn=(bpdc, ip))
    assert net.weight.equal(w) and net.gain.equal(a) and net.state.x_out.equal(x)
    assert bpdc.state[net.weight]["step"] == 1 and ip.state[net.gain]["step"] == 1


@needs_native
def test_one_call_divergence_raises_as_bpdc_step():
    net, bpdc, ip = pair()
    bpdc.param_groups[0]["lr"] = 1e300
    with pytest.raises(FloatingPointError, match="BPDC update 1"):
        net.step(U, target=torch.full((3,), 1e300, dtype=F64), learn=(bpdc, ip))
    assert bpdc.state[net.weight]["step"] == 1
    assert ip.state[net.gain].get("step", 0) == 0  # IP not applied, as after bpdc.step() raised
    with pytest.raises(RuntimeError, match="twice"):
        bpdc.step()


def test_outside_the_one_call_route_the_optimizers_step():
    """Hooks run, batches, a subclass, no target, another order: each opt.step() is called."""
    calls = []
    net, bpdc, ip = pair()
    bpdc.register_step_pre_hook(lambda opt, a, k: calls.append("bpdc"))
    net.step(U, target=D, learn=(bpdc, ip))
    assert calls == ["bpdc"] and bpdc.state[net.weight]["step"] == 1
    ref, rb, ri = pair()
    ref.step(U, target=D)
    rb.step()
    ri.step()
    assert net.weight.equal(ref.weight) and net.gain.equal(ref.gain)
    net, bpdc, ip = pair()
    net.reset_state(2, generator=torch.Generator().manual_seed(1))
    net.step(U.expand(2, 4), target=D.expand(2, 3), learn=(ip, bpdc))  # batch 2, IP first
    assert bpdc.state[net.weight]["step"] == 1 and ip.state[net.gain]["step"] == 1
    net, bpdc, ip = pair()
    with pytest.raises(RuntimeError, match="needs a reservoir step with a target"):
        net.step(U, learn=(bpdc,))
    net, bpdc, ip = pair()
    with pytest.raises(RuntimeError, match="twice"):  # the same optimizer twice
        net.step(U, target=D, learn=(bpdc, bpdc))


@needs_native
def test_odd_layouts_and_later_hooks_take_the_three_calls():
    """Inputs the kernel cannot read by address (strided views, a stride-0 expansion) and hooks registered between calls -- on the second optimizer, or globally -- each
    give the three calls' results (the hooks run)."""
    wide = torch.zeros(8, dtype=F64)
    wide[::2] = U
    pairs = torch.zeros(3, 2, dtype=F64)
    pairs[:, 0] = D
    odd = [(wide[::2], D), (U, pairs[:, 0]), (U[:1].expand(4), D)]
    one, ob, oi = pair()
    three, tb, ti = pair()
    calls = []

    def both(u, d):
        one.step(u, target=d, learn=(ob, oi))
        three.step(u, target=d)
        tb.step()
        ti.step()

    for u, d in [(U, D), *odd, (U, D)]:
        both(u, d)
    handles = [oi.register_step_post_hook(lambda opt, a, k: calls.append("ip"))]
    both(U, D)
    handles.append(register_optimizer_step_pre_hook(
        lambda opt, a, k: calls.append("global")))
    try:
        both(U, D)
    finally:
        for h in handles:
            h.remove()
    both(U, D)
    # the global hook: ob, oi (then oi's own), tb, ti; none after both are removed
    assert calls == ["ip", "global", "global", "ip", "global", "global"]
    assert one.last_step.result is not None  # the one-call route again
    for attr in ("weight", "gain", "bias"):
        assert getattr(one, attr).equal(getattr(three, attr))
    assert one.state.x_out.equal(three.state.x_out)
    assert ob.state[one.weight]["step"] == tb.state[three.weight]["step"] == 8


@needs_native
def test_one_call_follows_changed_hyper_parameters_and_reset():
    one, ob, oi = pair()
    three, tb, ti = pair()
    for t in range(6):
        if t == 2:  # edit the groups between calls: the next call reads them
            for o in (ob, tb):
                o.param_groups[0]["eps"] = 0.05
            for o in (oi, ti):
                o.param_groups[0]["mu"] = 0.3
                o.param_groups[0]["a_max"] = 1.5
        if t == 4:
            for n in (one, three):
                n.reset_state(generator=torch.Generator().manual_seed(3))
        one.step(U * t, target=D, learn=(ob, oi))
        three.step(U * t, target=D)
        tb.step()
        ti.step()
    for attr in ("weight", "gain", "bias"):
        assert getattr(one, attr).equal(getattr(three, attr))


@pytest.mark.parametrize("learn", [5, "bpdc", (object(),)])
def test_learn_that_is_not_a_sequence_of_optimizers_is_named(learn):
    net = Reservoir(n_inputs=2, n_outputs=1, n_reservoir=20, seed=0)
    with pytest.raises(TypeError, match="learn must"):
        net.step(torch.zeros(2), target=torch.zeros(1), learn=learn)


@needs_native
@pytest.mark.parametrize("dtype", [F64, torch.float32])
def test_held_results_are_never_overwritten(dtype):
    """The one-call route reuses its two state buffers only when nothing else refers to them:
    outputs, traces (and the tensors read from them), state tensors and numpy views held
    across later steps keep their values -- checked against clones taken on the three-call
    route -- and the returned output shares memory with nothing else (its own allocation)."""
    u, d = task(T=40, R=12, O=15)
    u, d = u.to(dtype), d.to(dtype)
    nets = [Reservoir.paper(12, 15, 30, seed=2, dtype=dtype) for _ in range(2)]
    learns = [(BPDC(n, lr=0.05), IntrinsicPlasticity(n, lr=0.002)) for n in nets]
    for n in nets:
        n.reset_state(generator=torch.Generator().manual_seed(3))
    held, ref = [], []
    for t in range(40):
        q = nets[0].step(u[t], target=d[t], learn=learns[0])
        q3 = nets[1].step(u[t], target=d[t])
        for o in learns[1]:
            o.step()
        tr, tr3 = nets[0].last_step, nets[1].last_step
        assert q.data_ptr() != nets[0].state.x_out.data_ptr()
        # its own memory, no view of a shared block (a held output keeps only itself alive)
        assert q._base is None and q.untyped_storage().nbytes() == q.numel() * q.element_size()
        item = [q]
        want = [q3.clone()]
        if t % 3 == 0:  # a held trace, read later
            item.append(tr)
            want.append(tr3.err.clone())
        if t % 4 == 1:  # a tensor of the state, and a numpy view of the kernel buffer
            item += [nets[0].state.y_res, tr.result.arr[0, 0, :5]]
            want += [nets[1].state.y_res.clone(), tr3.result.arr[0, 0, :5].copy()]
        if t == 20:  # a plain step in between: a state the lane did not make
            nets[0].step(u[t]), nets[1].step(u[t])
        held.append(item)
        ref.append(want)
    for item, want in zip(held, ref):
        assert torch.equal(item[0], want[0])
        rest = item[1:]
        if rest and not isinstance(rest[0], torch.Tensor):
            assert torch.equal(rest[0].err, want[1])
            rest, want = rest[1:], want[2:]
        else:
            want = want[1:]
        if rest:
            assert torch.equal(rest[0], want[0]) and (rest[1] == want[1]).all()
    same_state((nets[0], learns[0], torch.zeros(1)), (nets[1], learns[1], torch.zeros(1)),
               exact=True)


@needs_native
def test_one_call_after_the_plan_cache_is_replaced_or_rebuilt():
    # `.to()` and `load_state_dict` give the module a new plan cache (so a new lane); an in-place
    # write to a fixed row of `weight` rebuilds the plan in the same cache (the same lane): the
    # one-call route goes on bitwise as the three calls, each lane reading the cache that holds it
    def go(one):
        net = Reservoir.paper(n_inputs=4, n_outputs=3, n_reservoir=20, seed=2)
        learn = (BPDC(net, lr=0.05), IntrinsicPlasticity(net, lr=0.002))
        u, d = task(T=30, R=4, O=3)
        u, d = u.to(F64), d.to(F64)
        net.reset_state(generator=torch.Generator().manual_seed(1))
        outs, lanes = [], []
        for t in range(30):
            if t == 10:
                net.to("cpu")
            if t == 20:
                sd = net.state_dict()
                sd["gain"] = sd["gain"] * 1.1
                net.load_state_dict(sd)
            if t == 25:
                with torch.no_grad():
                    net.weight[:, 5] *= 1.01  # a reservoir row (rows :3 are the outputs)
            if one:
                outs.append(net.step(u[t], target=d[t], learn=learn))
                lane = net.plan_cache.lane
                assert lane.plans is net.plan_cache and net.last_step.result is not None
                lanes.append(lane)
            else:
                outs.append(net.step(u[t], target=d[t]))
                for o in learn:
                    o.step()
        return net, learn, torch.stack(outs), lanes

    *a, lanes = go(True)
    *b, _ = go(False)
    assert lanes[9] is not lanes[10] and lanes[10] is lanes[19] and lanes[19] is not lanes[20]
    assert lanes[20] is lanes[29]
    same_state(a, b, exact=True)
