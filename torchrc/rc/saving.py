"""Save and load a whole reservoir model in one call, loadable with ``weights_only=True``.

    torchrc.rc.save(net, "esn.pt")              # weights, knobs, installed readout, state
    net = torchrc.rc.load("esn.pt")             # the same Reservoir, ready to run/generate

The file is a plain ``torch.save`` of a dict of tensors, numbers, strings and lists (format
``torchrc.reservoir/1``)::

    {"format": ..., "init": {constructor arguments}, "state_dict": net.state_dict(),
     "state": {"x": (K, B, N) activations, "y_res": (K, B, M) activities} or None}

so ``torch.load(path, weights_only=True)`` reads it without unpickling code. The readout of
``torchrc.rc.fit`` / ``set_readout`` lives in the network's output rows and ``out_bias``, so
it is saved with it; the dynamic state (what ``net.x``/``net.y`` hold) is saved when there is
one, and ``load`` reinstalls it (a generation continues where it stopped). The write is
atomic (``torchrc.atomic.atomic_path``).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import torch

from torchrc.atomic import atomic_path
from torchrc.errors import CheckpointError

if TYPE_CHECKING:
    from torchrc.reservoir.network import Reservoir
    from torchrc.types import Device

__all__ = ["FORMAT", "load", "save"]

FORMAT = "torchrc.reservoir/1"


def _init_args(net) -> dict:
    seeds = [s if isinstance(s, int) else 0 for s in net.seeds]
    args = dict(n_inputs=net.n_inputs, n_outputs=net.n_outputs, n_reservoir=net.n_reservoir,
                **net.config.as_dict(), sparseness=dict(net.sparseness),
                init_range=dict(net.init_range), state_range=net.state_range,
                settle_steps=net.settle_steps, predict_seed=net.predict_seed,
                dtype=str(net.dtype).removeprefix("torch."), native=net.native)  # fmt: skip
    if net.stacked:
        args["seeds"] = seeds
    else:
        args["seed"] = seeds[0]
    return args


def save(net: Reservoir, path: str | Path) -> Path:
    """Write a reservoir, its readout and its exact state to one file.

    Parameters
    ----------
    net : torchrc.Reservoir
        Single or stacked.
    path : str or Path
        The file (written atomically).

    Returns
    -------
    Path
        ``path``.
    """
    st = net.state
    state = None
    if st.x_out is not None:  # activations x = [x_O, x_M] and the activities y_M, exactly
        state = {"x": torch.cat((st.x_out, st.x_res), dim=-1).detach().cpu().clone(),
                 "y_res": st.y_res.detach().cpu().clone()}
    payload = {"format": FORMAT, "init": _init_args(net),
               "state_dict": {k: v.detach().cpu() for k, v in net.state_dict().items()},
               "state": state}  # fmt: skip
    path = Path(path)
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)
    return path


def load(path: str | Path, *, device: Device | None = None) -> Reservoir:
    """The ``torchrc.Reservoir`` saved by ``save`` (read with ``weights_only=True``).

    Parameters
    ----------
    path : str or Path
        A file written by ``save``.
    device : torch.device or str, optional
        Move the network there.

    Returns
    -------
    torchrc.Reservoir
        With its weights, readout and state.

    Raises
    ------
    CheckpointError
        A file of another format.
    """
    from torchrc.reservoir import Reservoir

    payload = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a torchrc reservoir file (format {FORMAT})")
    init = dict(payload["init"])
    init["dtype"] = getattr(torch, init["dtype"])
    net = Reservoir(**init)
    net.load_state_dict(payload["state_dict"])
    state = payload.get("state")
    if state is not None:
        net.reset_state(state["x"].shape[1], x0=state["x"])
        net.state.y_res = state["y_res"].to(net.dtype)
    return net.to(device) if device is not None else net
