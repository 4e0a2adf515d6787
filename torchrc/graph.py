"""Write one step module as a graph file: TorchScript, torch.export or ONNX.

The one writer behind ``torchrc.models.export.export_step`` (IK models) and
``torchrc.rc.export_esn_step`` (echo-state networks). ``step(u, state) -> (out, state_next)``
is traced with ``example = (u, state)``:

* ``torchscript`` -- ``torch.jit.trace`` + ``torch.jit.save`` (deprecated in torch 2.13, kept on
  purpose: it is the one format libtorch C++ loads without a compiler);
* ``pt2`` -- ``torch.export.save`` of the ``torch.export`` program;
* ``onnx`` -- ``torch.onnx.export(dynamo=True)``; needs ``onnx`` and ``onnxscript``
  (``pip install 'torchrc[export]'``), else a ``ValueError`` saying so.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import torch
from torch import nn

__all__ = ["FORMATS", "write_step_graph"]

#: The graph formats, in the order the CLI lists them.
FORMATS = ("torchscript", "onnx", "pt2")


def write_step_graph(step: nn.Module, example: tuple, path: Path, fmt: str,
                     output_names: tuple[str, str] = ("out", "state_next")) -> None:
    """Trace ``step`` on ``example`` and write it to ``path`` in format ``fmt``.

    Parameters
    ----------
    step : torch.nn.Module
        ``step(u, state) -> (out, state_next)``, in eval mode.
    example : tuple of torch.Tensor
        ``(u, state)`` to trace with.
    path : pathlib.Path
        The file written (the caller makes it atomic).
    fmt : str
        One of ``FORMATS``.
    output_names : tuple of str
        The ONNX names of the two outputs (the inputs are ``u`` and ``state``).
    """
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {FORMATS}, got {fmt!r}")
    with torch.no_grad():
        if fmt == "torchscript":
            with warnings.catch_warnings():   # deprecated in torch 2.13; kept (module docstring)
                warnings.filterwarnings("ignore", category=DeprecationWarning,
                                        message=r".*torch\.jit.*")
                torch.jit.save(torch.jit.trace(step, example), str(path))
        elif fmt == "pt2":
            torch.export.save(torch.export.export(step, example), str(path))
        else:
            try:
                import onnx  # noqa: F401
                import onnxscript  # noqa: F401
            except ImportError as exc:
                raise ValueError(f"ONNX export needs the packages onnx and onnxscript ({exc}); "
                                 "pip install 'torchrc[export]'") from None
            prog = torch.onnx.export(step, example, input_names=["u", "state"],
                                     output_names=list(output_names), dynamo=True,
                                     external_data=False, verbose=False)
            prog.save(str(path), external_data=False)
