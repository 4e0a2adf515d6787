"""Export a trained model's single step for a real-time control loop (TorchScript or ONNX).

The exported graph is one time step, state in -> joint angles and state out::

    q, s_next = step(u, s)
    u  (12,)  float32  [o_left, o_right, e_left, e_right]: tool-tip offsets (wrist frames W) and
                       tool-tip targets (world frame), metres
    s  (S,)   float32  the model's state (reservoir: activations x of eqs. 2-5, S = 15 + 500;
                       GRU: hidden state, S = layers * hidden; MLP: a dummy (1,))
    q  (15,)  float32  joint angles in ``robot.joint_names`` order, radians (hip height in metres),
                       clamped to the joint limits

Start from ``initial_state`` and, for a recurrent model, step ``settle_steps`` times on the first
input before using the output — exactly the ``predict`` protocol. Both are written next to the
model file as ``FILE.json`` (with joint names, limits and units), so a C++ or ROS node needs
nothing else.

Reservoir step (eqs. 2-4): ``y = [x_O, f(a ∘ x_M + b)]``, ``x' = W [ (u - c) / σ, y ]``, ``q = x'_O``.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import torch
from torch import nn

from torchrc.models.registry import kind_of

__all__ = ["FORMATS", "export_step", "step_module"]

FORMATS = ("torchscript", "onnx")


class ReservoirStep(nn.Module):
    """One step of a single :class:`torchrc.Reservoir`: (u (R,), x (N,)) -> (q (O,), x' (N,))."""

    def __init__(self, net, lower, upper) -> None:
        super().__init__()
        if net.n_networks != 1:
            raise ValueError("export needs a single network (Reservoir.select(k) picks one)")
        f32 = torch.float32
        self.n_outputs = int(net.n_outputs)
        self.register_buffer("weight", net.weight.detach()[0].to(f32).clone())
        self.register_buffer("gain", net.gain.detach()[0].to(f32).clone())
        self.register_buffer("bias", net.bias.detach()[0].to(f32).clone())
        self.register_buffer("centre", net.input_centre.detach().to(f32).clone())
        self.register_buffer("scale", net.input_scale.detach().to(f32).clone())
        self.register_buffer("lower", lower.to(f32).clone())
        self.register_buffer("upper", upper.to(f32).clone())

    def forward(self, u: torch.Tensor, x: torch.Tensor):
        O = self.n_outputs
        y_res = torch.sigmoid(self.gain * x[O:] + self.bias)
        z = torch.cat([(u - self.centre) / self.scale, x[:O], y_res])
        x_next = self.weight @ z
        q = torch.minimum(torch.maximum(x_next[:O], self.lower), self.upper)
        return q, x_next


class GRUStep(nn.Module):
    """One step of the GRU baseline: (u (12,), h (L·H,)) -> (q (15,), h')."""

    def __init__(self, model, lower, upper) -> None:
        super().__init__()
        self.gru = copy.deepcopy(model.gru).float().cpu()
        self.readout = copy.deepcopy(model.readout).float().cpu()
        self.layers = int(model.hparams.num_layers)
        self.hidden = int(model.hparams.hidden_size)
        for name in ("u_mean", "u_std", "q_mean", "q_std"):
            self.register_buffer(name, getattr(model, name).detach().float().cpu().clone())
        self.register_buffer("lower", lower.float().clone())
        self.register_buffer("upper", upper.float().clone())

    def forward(self, u: torch.Tensor, h: torch.Tensor):
        x = ((u - self.u_mean) / self.u_std).reshape(1, 1, -1)
        y, h_next = self.gru(x, h.reshape(self.layers, 1, self.hidden))
        q = self.q_mean + self.q_std * self.readout(y.reshape(-1))
        q = torch.minimum(torch.maximum(q, self.lower), self.upper)
        return q, h_next.reshape(-1)


class FeedForwardStep(nn.Module):
    """A state-less model (MLP) as a step: (u (12,), s (1,)) -> (q (15,), s)."""

    def __init__(self, model, lower, upper) -> None:
        super().__init__()
        self.net = copy.deepcopy(model.net).float().cpu().eval()
        for name in ("u_mean", "u_std", "q_mean", "q_std"):
            self.register_buffer(name, getattr(model, name).detach().float().cpu().clone())
        self.register_buffer("lower", lower.float().clone())
        self.register_buffer("upper", upper.float().clone())

    def forward(self, u: torch.Tensor, s: torch.Tensor):
        q = self.q_mean + self.q_std * self.net(((u - self.u_mean) / self.u_std).reshape(1, -1))
        return torch.minimum(torch.maximum(q.reshape(-1), self.lower), self.upper), s


def step_module(model):
    """model -> (step nn.Module, initial_state (S,) float32, settle_steps int)."""
    robot = model.robot
    lo, hi = robot.lower.detach().cpu(), robot.upper.detach().cpu()
    net = getattr(model, "reservoir", None)
    kind = kind_of(model) or type(model).__name__
    if net is not None and kind != "esn":      # the ESN's readout is not the network's w_out
        net = copy.deepcopy(net).cpu()
        gen = torch.Generator().manual_seed(net.predict_seed)
        x0 = net.reset_state(1, generator=[gen])[0, 0]
        return ReservoirStep(net, lo, hi).eval(), x0.float(), int(net.settle_steps)
    if hasattr(model, "gru"):
        n = int(model.hparams.num_layers) * int(model.hparams.hidden_size)
        return GRUStep(model, lo, hi).eval(), torch.zeros(n), int(model.settle_steps)
    if kind == "mlp":
        return FeedForwardStep(model, lo, hi), torch.zeros(1), 0
    raise ValueError(f"export supports the reservoir, GRU and MLP models, not {kind}")


def export_step(model, out, fmt: str = "torchscript") -> Path:
    """Write the model's step to ``out`` (TorchScript ``.pt`` or ONNX ``.onnx``) and ``out.json``.

    Returns the path written. ``ValueError`` for an unknown format or model kind.
    """
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {FORMATS}, got {fmt!r}")
    out = Path(out)
    step, x0, settle = step_module(model)
    u0 = torch.zeros(12)
    tmp = out.with_name(out.name + ".tmp")
    with torch.no_grad():
        if fmt == "torchscript":
            torch.jit.save(torch.jit.trace(step, (u0, x0)), str(tmp))
        else:
            torch.onnx.export(step, (u0, x0), str(tmp), input_names=["u", "state"],
                              output_names=["q", "state_next"], dynamo=False)
    robot = model.robot
    meta = {
        "format": fmt, "model": type(model).__name__, "robot": getattr(robot, "name", None),
        "inputs": {"u": [12, "[o_left, o_right, e_left, e_right] in metres (offsets in the "
                             "wrist frames W, targets in the world frame)"],
                   "state": [int(x0.numel()), "model state; start from initial_state"]},
        "outputs": {"q": [robot.dof, "joint angles in joint_names order (rad; prismatic: m), "
                                     "clamped to the limits"],
                    "state_next": [int(x0.numel()), "feed back as state"]},
        "settle_steps": settle, "joint_names": list(robot.joint_names),
        "lower": robot.lower.tolist(), "upper": robot.upper.tolist(),
        "initial_state": x0.tolist(),
    }
    tmp.replace(out)
    side = out.with_name(out.name + ".json")
    side_tmp = side.with_name(side.name + ".tmp")
    side_tmp.write_text(json.dumps(meta, indent=1))
    side_tmp.replace(side)
    return out
