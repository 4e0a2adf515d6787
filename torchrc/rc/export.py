"""Export a trained echo-state network's single step (TorchScript, torch.export or ONNX).

The exported graph is one step of the general form (``torchrc.reservoir.step.esn_step``)
for one network and one state, with dense weights, in the network's dtype::

    y, s_next = step(u, s)
    u (R,)   raw input (the encoding (u - centre) / scale is inside)
    s (N,)   the state [y_O, x]: the last outputs (O) and reservoir activities (M); start from
             zeros (or net.y[0, 0])
    y (O,)   the outputs W_out [u_enc, y_O, x(k+1)] + b_out (the installed readout)

    z      = [(u - centre) / scale, y_O, x]
    x(k+1) = (1 - a) x + a f(g * (W_res z) + b)
    y      = W_out [u_enc, y_O, x(k+1)] + b_out,     s_next = [y, x(k+1)]

Formats as ``torchrc.models.export``: ``torchscript`` (``torch.jit.trace``; what libtorch C++
loads), ``pt2`` (``torch.export.save``) and ``onnx`` (``torch.onnx.export(dynamo=True)``; needs
``onnx`` and ``onnxscript``). A closed loop (generation) feeds ``y`` back as ``u``.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import torch
from torch import nn

from torchrc.atomic import atomic_path
from torchrc.graph import FORMATS, write_step_graph

if TYPE_CHECKING:
    from torchrc.reservoir.network import Reservoir

__all__ = ["ESNStep", "export_esn_step"]



class ESNStep(nn.Module):
    """One step of a single general-form ``torchrc.Reservoir`` (module docstring)."""

    def __init__(self, net: Reservoir) -> None:
        super().__init__()
        if net.stacked:
            raise ValueError("export needs a single network (Reservoir.select(k) picks one)")
        cfg = net.config
        if cfg.paper_form or cfg.readout != "after":
            raise ValueError("export_esn_step exports the echo-state form (readout='after'); "
                             "the paper's network: torchrc.models.export")
        O = net.n_outputs
        w = net.weight.detach()[0]
        self.n_outputs, self.leak, self.activation = O, float(cfg.leak_rate), cfg.activation
        self.register_buffer("w_out", w[:O].clone())
        self.register_buffer("w_res", w[O:].clone())
        self.register_buffer("gain", net.gain.detach()[0].clone())
        self.register_buffer("bias", net.bias.detach()[0].clone())
        ob = net.out_bias
        self.register_buffer("out_bias", (ob.detach()[0] if ob is not None
                                          else torch.zeros(O, dtype=w.dtype)).clone())  # fmt: skip
        self.register_buffer("centre", net.input_centre.detach().clone())
        self.register_buffer("scale", net.input_scale.detach().clone())

    def forward(self, u: torch.Tensor, s: torch.Tensor):
        O = self.n_outputs
        u_enc = (u - self.centre) / self.scale
        x = s[O:]
        v = self.gain * (self.w_res @ torch.cat([u_enc, s])) + self.bias
        if self.activation == "tanh":
            f = torch.tanh(v)
        elif self.activation == "logistic":
            f = torch.sigmoid(v)
        else:
            f = v
        x_new = x + self.leak * (f - x) if self.leak != 1.0 else f
        y = self.w_out @ torch.cat([u_enc, s[:O], x_new]) + self.out_bias
        return y, torch.cat([y, x_new])


def export_esn_step(net: Reservoir, out: str | Path, fmt: str = "torchscript") -> Path:
    """Write the step of ``net`` (module docstring) to ``out``.

    Parameters
    ----------
    net : torchrc.Reservoir
        A single echo-state network (``readout="after"``).
    out : str or Path
        The file to write (its folder must exist).
    fmt : str
        "torchscript", "pt2" or "onnx".

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    ValueError
        An unknown format or a network that is not a single echo-state one.
    FileNotFoundError
        ``out``'s folder does not exist.
    """
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {FORMATS}, got {fmt!r}")
    out = Path(out)
    if not out.parent.is_dir():
        raise FileNotFoundError(f"cannot write {out}: the folder {out.parent} does not exist")
    step = ESNStep(net).eval()
    example = (torch.zeros(net.n_inputs, dtype=net.dtype),
               torch.zeros(net.n_neurons, dtype=net.dtype))  # fmt: skip
    with atomic_path(out) as tmp:
        write_step_graph(step, example, tmp, fmt, ("y", "state_next"))
    return out
