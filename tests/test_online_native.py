"""The public per-sample online path ``net.step(u, target=d); bpdc.step(); ip.step()`` on the
native route equals the PyTorch reference (``native=False``) in float64 to 1e-12: every kernel
(step, BPDC, IP) for single and stacked networks, batches, output feedback, per-network
hyper-parameters, and the bookkeeping (steps counted, a step applied twice refused)."""

import pytest
import torch
from reservoir_task import needs_native, task  # tests/reservoir_task.py

from torchrc.optim import BPDC, IntrinsicPlasticity
from torchrc.reservoir.network import Reservoir

F64 = torch.float64
TOL = {"rtol": 1e-12, "atol": 1e-12}

CASES = {  # name: (Reservoir kwargs, batch, BPDC kwargs, IP kwargs)
    "table-I": ({"n_inputs": 12, "n_outputs": 15, "n_reservoir": 100, "seed": 1}, 1, {}, {}),
    "feedback": ({"n_inputs": 4, "n_outputs": 3, "n_reservoir": 20, "seed": 0,
                  "sparseness": {"output_output": 0.3}}, 1, {}, {}),
    "batch-3": ({"n_inputs": 4, "n_outputs": 3, "n_reservoir": 20, "seed": 2,
                 "sparseness": {"output_output": 0.3}}, 3, {}, {}),
    "stacked": ({"n_inputs": 4, "n_outputs": 3, "n_reservoir": 20, "seeds": [3, 4]}, 2,
                {"eps": [0.002, 0.01], "lr_scale": [1.0, 0.5]},
                {"mu": [0.1, 0.2], "lr_scale": [1.0, 2.0]}),
}


def online_run(name, use_native, steps=25):
    kw, batch, bkw, ikw = CASES[name]
    net = Reservoir.paper(dtype=F64, native=use_native, **kw)
    bpdc = BPDC(net, lr=0.05, **bkw)
    ip = IntrinsicPlasticity(net, lr=0.002, **ikw)
    u, d = task(T=steps, R=net.n_inputs, O=net.n_outputs)
    net.reset_state(batch, generator=torch.Generator().manual_seed(7))
    outs, losses = [], []
    shift = torch.linspace(0, 0.1, batch, dtype=F64)[:, None]
    for t in range(steps):
        ub, db = u[t] + shift, d[t] + shift  # (B, R), (B, O): a different sample per state
        if t == 5:  # one step without a target: BPDC has no e(k) for the next step
            outs.append(net.step(ub))
            ip.step()
            continue
        outs.append(net.step(ub, target=db))
        losses.append(bpdc.step())
        ip.step()
    return net, bpdc, ip, torch.stack(outs), torch.stack(losses)


@needs_native
@pytest.mark.parametrize("name", list(CASES))
def test_native_online_steps_equal_the_torch_reference(name):
    fast, slow = online_run(name, True), online_run(name, False)
    assert fast[0].last_step.result is not None  # the native route ran
    assert slow[0].last_step.result is None
    for a, b in zip(fast[3:], slow[3:]):
        torch.testing.assert_close(a, b, **TOL)
    for attr in ("weight", "gain", "bias"):
        torch.testing.assert_close(getattr(fast[0], attr), getattr(slow[0], attr), **TOL)
    assert fast[0].weight[:, fast[0].n_outputs:].equal(slow[0].weight[:, slow[0].n_outputs:])
    for i in (1, 2):  # the optimizers counted the same updates
        (sf,), (ss,) = fast[i].state.values(), slow[i].state.values()
        assert sf["step"] == ss["step"]


@needs_native
def test_native_update_by_hand():
    """One native BPDC + IP update against the equations written out (batch 1, no feedback)."""
    net = Reservoir.paper(4, 3, 20, seed=5, dtype=F64)
    bpdc, ip = BPDC(net, lr=0.1, eps=0.002), IntrinsicPlasticity(net, lr=0.01, mu=0.2)
    net.reset_state(generator=torch.Generator().manual_seed(1))
    w0, a0, b0 = net.weight.clone(), net.gain.clone(), net.bias.clone()
    d = torch.tensor([0.1, -0.2, 0.3], dtype=F64)
    net.step(torch.tensor([0.2, 0.1, -0.1, 0.3], dtype=F64), target=d)
    tr = net.last_step
    z, e = tr.pre[0, 0], tr.err[0, 0]
    x, y = tr.x_res[0, 0].clone(), tr.y_res[0, 0].clone()
    bpdc.step()
    ip.step()
    m = net.mask[0, :3].to(F64)
    pm = m.any(0).to(F64)
    norm = (z * z * pm).sum() + 0.002
    w_ref = (w0[0, :3] - 0.1 * torch.outer(e, z) / norm) * m
    torch.testing.assert_close(net.weight[0, :3], w_ref, **TOL)
    mu = 0.2
    db = 0.01 * (1 - (2 + 1 / mu) * y + y * y / mu)
    torch.testing.assert_close(net.bias[0], b0[0] + db, **TOL)
    torch.testing.assert_close(net.gain[0], a0[0] + 0.01 / a0[0] + x * db, **TOL)


@needs_native
def test_native_update_refuses_a_step_twice_and_reports_divergence():
    net = Reservoir.paper(4, 3, 20, seed=5, dtype=F64)
    bpdc = BPDC(net, lr=0.1)
    net.reset_state()
    net.step(torch.zeros(4, dtype=F64), target=torch.zeros(3, dtype=F64))
    bpdc.step()
    with pytest.raises(RuntimeError, match="twice"):
        bpdc.step()
    net.step(torch.zeros(4, dtype=F64), target=torch.full((3,), 1e300, dtype=F64))
    bpdc.param_groups[0]["lr"] = 1e300
    with pytest.raises(FloatingPointError, match="non-finite"):
        bpdc.step()
