"""Export a trained model's single step for a real-time control loop (TorchScript or ONNX).

The exported graph is one time step, state in -> joint angles and state out::

    q, s_next = step(u, s)
    u  (12,)  float32  [o_left, o_right, e_left, e_right]: tool-tip offsets (wrist frames W) and
                       tool-tip targets (world frame), metres
    s  (S,)   float32  the model's state (reservoir: activations x of eqs. 2-5, S = 15 + 500;
                       GRU: hidden state, S = layers * hidden; MLP: a dummy (1,))
    q  (15,)  float32  joint angles in ``robot.joint_names`` order, radians (hip height in metres),
                       clamped to the joint limits (rounded inwards to float32, so never past them)

The state is ``s = [m, q_last]``: the model's own state ``m`` (reservoir: activations x of
eqs. 2-5, ``M = 15 + 500``; GRU: hidden state, ``M = layers * hidden``; MLP: a dummy (1,)) followed
by the last command ``q_last`` (15,), so ``S = M + 15``.

**Never NaN.** A control loop must never command NaN: when the input ``u`` or the state holds
NaN/inf, or the network's output or next state would, the step *holds the last command*
(``q = q_last``; a NaN/inf ``q_last`` is replaced by the start posture, the joint-wise clamp of 0)
and keeps the model state unchanged (a non-finite model state is reset to ``initial_state``).
So one bad sample (a dropped sensor frame) costs one held step, not the rest of the run.

Start from ``initial_state`` and, for a recurrent model, step ``settle_steps`` times on the first
input before using the output — exactly the ``predict`` protocol. Both are written next to the
model file as ``FILE.json`` (with joint names, limits and units), so a C++ or ROS node needs
nothing else.

Formats: ``onnx`` (torch's dynamo exporter, ``torch.onnx.export(dynamo=True)``; needs ``onnx`` and
``onnxscript``: ``pip install 'torchrc[export]'``), ``pt2`` (``torch.export.save`` of the
``torch.export`` program: load with ``torch.export.load(f).module()``, or compile it for C++ with
AOTInductor) and ``torchscript`` (``torch.jit.trace``; deprecated in torch 2.13 but kept: it is
the one format libtorch C++ loads without a compiler -- torch.export's C++ route, AOTInductor,
compiles a platform-specific shared library at export time and needs a C++ toolchain there).

Files are written with ``torchrc.atomic.atomic_path`` (fresh temporary file, then rename):
a planted ``FILE.tmp`` (or a link of that name) is never touched. The folder must exist.

Reservoir step (eqs. 2-4): ``y = [x_O, f(a ∘ x_M + b)]``, ``x' = W [ (u - c) / σ, y ]``, ``q = x'_O``.
"""

from __future__ import annotations

import copy
import json
import os
from pathlib import Path
from typing import TYPE_CHECKING

import torch
from torch import nn

from torchrc.atomic import atomic_path, atomic_write
from torchrc.graph import FORMATS, write_step_graph
from torchrc.models.limits import inward_limits
from torchrc.models.registry import kind_of

if TYPE_CHECKING:
    from torchrc.models.base import IKModule

__all__ = ["FORMATS", "SafeStep", "export_step", "step_module"]



class ReservoirStep(nn.Module):
    """One step of a single ``torchrc.Reservoir``: (u (R,), x (N,)) -> (q (O,), x' (N,)),
    q unclamped (``SafeStep`` clamps and guards)."""

    def __init__(self, net) -> None:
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

    def forward(self, u: torch.Tensor, x: torch.Tensor):
        O = self.n_outputs
        y_res = torch.sigmoid(self.gain * x[O:] + self.bias)
        z = torch.cat([(u - self.centre) / self.scale, x[:O], y_res])
        x_next = self.weight @ z
        return x_next[:O], x_next


class GRUStep(nn.Module):
    """One step of the GRU baseline: (u (12,), h (L·H,)) -> (q (15,), h'), q unclamped."""

    def __init__(self, model) -> None:
        super().__init__()
        self.gru = copy.deepcopy(model.gru).float().cpu()
        self.readout = copy.deepcopy(model.readout).float().cpu()
        self.layers = int(model.hparams.num_layers)
        self.hidden = int(model.hparams.hidden_size)
        for name in ("u_mean", "u_std", "q_mean", "q_std"):
            self.register_buffer(name, getattr(model, name).detach().float().cpu().clone())

    def forward(self, u: torch.Tensor, h: torch.Tensor):
        x = ((u - self.u_mean) / self.u_std).reshape(1, 1, -1)
        y, h_next = self.gru(x, h.reshape(self.layers, 1, self.hidden))
        q = self.q_mean + self.q_std * self.readout(y.reshape(-1))
        return q, h_next.reshape(-1)


class FeedForwardStep(nn.Module):
    """A state-less model (MLP) as a step: (u (12,), s (1,)) -> (q (15,), s), q unclamped."""

    def __init__(self, model) -> None:
        super().__init__()
        self.net = copy.deepcopy(model.net).float().cpu().eval()
        for name in ("u_mean", "u_std", "q_mean", "q_std"):
            self.register_buffer(name, getattr(model, name).detach().float().cpu().clone())

    def forward(self, u: torch.Tensor, s: torch.Tensor):
        q = self.q_mean + self.q_std * self.net(((u - self.u_mean) / self.u_std).reshape(1, -1))
        return q.reshape(-1), s


def _finite(t: torch.Tensor) -> torch.Tensor:
    return torch.isfinite(t).all()


class SafeStep(nn.Module):
    """A model step that never commands NaN (module docstring).

    ``forward(u (12,), s (M + O,)) -> (q (O,), s')`` with ``s = [model state (M,), last command
    (O,)]``; q is clamped to the float32 limits rounded inwards; a NaN/inf input or state holds
    the last command.

    Parameters
    ----------
    inner : nn.Module
        The unclamped step ``(u (12,), x (M,)) -> (q (O,), x' (M,))``.
    x0 : Tensor, shape (M,)
        The model's initial state.
    lower, upper : Tensor, shape (O,)
        The joint limits.
    """

    def __init__(self, inner: nn.Module, x0: torch.Tensor, lower: torch.Tensor,
                 upper: torch.Tensor) -> None:
        super().__init__()
        self.inner = inner
        lo, hi = inward_limits(lower, upper, torch.float32)
        self.n_model = int(x0.numel())
        self.register_buffer("lower", lo)
        self.register_buffer("upper", hi)
        self.register_buffer("x0", x0.float().clone())
        self.register_buffer("start", torch.minimum(torch.maximum(torch.zeros_like(lo), lo), hi))

    def initial_state(self) -> torch.Tensor:
        """(M + O,) float32: the model's initial state and the start posture as last command."""
        return torch.cat([self.x0, self.start])

    def forward(self, u: torch.Tensor, s: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x, q_last = s[: self.n_model], s[self.n_model:]
        q_last = torch.where(torch.isfinite(q_last), q_last, self.start)
        q_raw, x_next = self.inner(u, x)
        ok = _finite(u) & _finite(x) & _finite(q_raw) & _finite(x_next)
        q = torch.where(ok, torch.minimum(torch.maximum(q_raw, self.lower), self.upper), q_last)
        x_keep = torch.where(torch.isfinite(x), x, self.x0)
        x_out = torch.where(ok, x_next, x_keep)
        return q, torch.cat([x_out, q])


def step_module(model: IKModule) -> tuple[SafeStep, torch.Tensor, int]:
    """A trained model's single step, as a module to export.

    Parameters
    ----------
    model : IKModule
        A trained reservoir, GRU or MLP model.

    Returns
    -------
    step : SafeStep
        The guarded step module (eval mode, float32, CPU).
    initial_state : Tensor, shape (M + O,)
        float32: the model's initial state and the start posture as last command.
    settle_steps : int
        Steps to run on the first input before using the output.

    Raises
    ------
    ValueError
        Another model kind, or a reservoir of several networks.
    """
    robot = model.robot
    lo, hi = robot.lower.detach().cpu(), robot.upper.detach().cpu()
    net = getattr(model, "reservoir", None)
    kind = kind_of(model) or type(model).__name__
    if net is not None and kind != "esn":      # the ESN's readout is not the network's w_out
        net = copy.deepcopy(net).cpu()
        gen = torch.Generator().manual_seed(net.predict_seed)
        x0 = net.reset_state(1, generator=[gen])[0, 0]
        inner, settle = ReservoirStep(net), int(net.settle_steps)
    elif hasattr(model, "gru"):
        n = int(model.hparams.num_layers) * int(model.hparams.hidden_size)
        inner, x0, settle = GRUStep(model), torch.zeros(n), int(model.settle_steps)
    elif kind == "mlp":
        inner, x0, settle = FeedForwardStep(model), torch.zeros(1), 0
    else:
        raise ValueError(f"export supports the reservoir, GRU and MLP models, not {kind}")
    step = SafeStep(inner.eval(), x0.float(), lo, hi).eval()
    return step, step.initial_state(), settle


def export_step(model: IKModule, out: str | os.PathLike, fmt: str = "torchscript") -> Path:
    """Write the model's step (``step_module``) to ``out`` and its description to
    ``out.json``.

    Parameters
    ----------
    model : IKModule
        A trained reservoir, GRU or MLP model.
    out : str or os.PathLike
        The file to write (its folder must exist).
    fmt : {"torchscript", "onnx", "pt2"}
        TorchScript ``.pt``, ONNX ``.onnx`` or torch.export ``.pt2`` (``FORMATS``).

    Returns
    -------
    Path
        The path written.

    Raises
    ------
    ValueError
        An unknown format or model kind.
    FileNotFoundError
        ``out``'s folder does not exist.
    """
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {FORMATS}, got {fmt!r}")
    out = Path(out)
    if not out.parent.is_dir():
        raise FileNotFoundError(f"cannot write {out}: the folder {out.parent} does not exist")
    step, s0, settle = step_module(model)
    robot = model.robot
    O = robot.dof
    with atomic_path(out) as tmp:
        write_step_graph(step, (torch.zeros(12), s0), tmp, fmt, ("q", "state_next"))
    meta = {
        "format": fmt, "model": type(model).__name__, "robot": getattr(robot, "name", None),
        "inputs": {"u": [12, "[o_left, o_right, e_left, e_right] in metres (offsets in the "
                             "wrist frames W, targets in the world frame)"],
                   "state": [int(s0.numel()), f"[model state ({step.n_model}), last command "
                             f"({O})]; start from initial_state"]},
        "outputs": {"q": [O, "joint angles in joint_names order (rad; prismatic: m), "
                             "clamped to the limits; never NaN: a NaN/inf input or state holds "
                             "the last command"],
                    "state_next": [int(s0.numel()), "feed back as state"]},
        "settle_steps": settle, "joint_names": list(robot.joint_names),
        "lower": step.lower.tolist(), "upper": step.upper.tolist(),
        "initial_state": s0.tolist(),
        "on_nan": "hold the last command (state[-n_joints:]); the model state is kept",
    }
    atomic_write(out.with_name(out.name + ".json"), json.dumps(meta, indent=1))
    return out
