"""Reservoir computing with torchrc: one-step prediction of the Mackey-Glass series.

A 200-neuron reservoir (Table I connectivity) with one input and one linear output neuron learns
``s(k) -> s(k+1)`` online: BPDC on the connections into the output, intrinsic plasticity in the
reservoir, both learning rates decaying exponentially (``ExponentialLR``). Run it with
``python examples/mackey_glass.py [seed]``; ``tests/test_examples.py`` runs it too.
"""

import sys

import torch
from torch.optim.lr_scheduler import ExponentialLR

import torchrc
from torchrc.reservoir import run_epoch


def mackey_glass(n: int, tau: float = 17.0, dt: float = 0.1, warmup: int = 500) -> torch.Tensor:
    """dx/dt = 0.2 x(t - tau) / (1 + x(t - tau)^10) - 0.1 x(t), Euler steps of dt, sampled every 1."""
    lag, sub = round(tau / dt), round(1 / dt)
    x = [1.2] * (lag + 1)
    out = []
    for i in range((n + warmup) * sub):
        x_tau = x[-lag - 1]
        x.append(x[-1] + dt * (0.2 * x_tau / (1 + x_tau**10) - 0.1 * x[-1]))
        if i % sub == 0:
            out.append(x[-1])
    return torch.tensor(out[warmup:])


def main(seed: int = 0, epochs: int = 20, n_train: int = 2000) -> float:
    s = mackey_glass(n_train + 1001)
    s = ((s - s.mean()) / s.std()).float()       # zero mean, unit variance
    u, d = s[:-1, None], s[1:, None]             # input s(k), target s(k+1): (T, 1) each

    net = torchrc.Reservoir(n_inputs=1, n_outputs=1, n_reservoir=200, seed=seed)
    bpdc = torchrc.BPDC(net, lr=1.0, eps=0.002)  # eta: 1.0 -> 0.01 over the whole training
    ip = torchrc.IntrinsicPlasticity(net, lr=0.005, mu=0.1)  # 0.005 -> 1e-4
    steps = epochs * n_train                     # learning steps (one per sample)
    schedulers = [ExponentialLR(bpdc, gamma=(0.01 / 1.0) ** (1 / (steps - 1))),
                  ExponentialLR(ip, gamma=(1e-4 / 0.005) ** (1 / (steps - 1)))]
    for _ in range(epochs):
        # random state, one cycle without learning, then one cycle where after every sample
        # net.step(u[k], target=d[k]); bpdc.step(); ip.step(); each scheduler.step()
        # (run_epoch does exactly this, fused into one compiled call when it can)
        run_epoch(net, u[:n_train], d[:n_train], bpdc, ip, schedulers,
                  learn_cycles=1, washout_cycles=1)

    with torch.no_grad():                        # test on the next 1000 samples, no learning
        net.reset_state()
        net(u[:n_train])                         # run in on the training part
        pred = net(u[n_train:])                  # (1000, 1)
    target = d[n_train:]
    nrmse = ((pred - target).square().mean() / target.var()).sqrt().item()
    persistence = ((u[n_train:] - target).square().mean() / target.var()).sqrt().item()
    print(f"one-step NRMSE {nrmse:.4f} (predicting s(k+1) = s(k): {persistence:.4f})")
    return nrmse


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 0)
