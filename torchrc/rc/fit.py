"""Offline training of a reservoir's readout: run the inputs once, drop the washout once, fit.

    net = torchrc.Reservoir(1, 1, 500, readout_inputs=True, dtype=torch.float64)
    readout = torchrc.rc.fit(net, u, y, readout=Ridge(1e-8), washout=500)
    y_hat = torchrc.rc.predict(net, u_test)         # continues the state

``fit`` resets the state (the config's ``state_init``), collects the states of the whole
series in native runs of ``chunk`` steps (the state continues between chunks, so the states are
those of one run; the chunks only pace the progress bar), drops the first ``washout`` rows once,
fits the readout on what the outputs read (``net.features``: ``[u_enc, x]`` with
``readout_inputs=True``, else ``x``) and installs it as the network's output rows
(``net.set_readout``), so ``net.step``, ``net.forward`` and ``net.generate`` use it.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING

import torch

from torchrc.errors import DataError
from torchrc.rc.checks import as_series, check_washout
from torchrc.rc.progress import Progress
from torchrc.types import TensorLike

if TYPE_CHECKING:
    from torchrc.readouts.base import Readout
    from torchrc.reservoir.network import Reservoir

__all__ = ["collect", "fit", "predict"]


@torch.no_grad()
def collect(net: Reservoir, u: TensorLike, *, reset: bool = False, chunk: int = 5000,
            progress: bool | None = None, log_dir: str | Path | None = None
            ) -> torch.Tensor:  # fmt: skip
    """The readout features of a raw input series (see the module docstring).

    Parameters
    ----------
    net : torchrc.Reservoir
        A single general-form reservoir.
    u : (T, R) or (T,)
        Raw inputs.
    reset : bool
        Start from ``net.reset_state()`` (else continue the current state; zeros if none).
    chunk : int
        Steps per native run (the state continues between runs; paces the progress bar).
    progress : bool, optional
        Show a tqdm bar (default: for long series only).
    log_dir : str or Path, optional
        TensorBoard folder (unused here; the signature of ``fit``).

    Returns
    -------
    torch.Tensor
        (T, F) features: ``[u_enc, x]`` with ``readout_inputs=True``, else ``x``.
    """
    u = as_series(u, "u", net.n_inputs)
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise DataError(f"chunk must be a positive int, got {chunk!r}")
    if reset:
        net.reset_state()
    T = u.shape[0]
    parts = []
    with Progress(T, "reservoir states", progress, log_dir) as bar:
        for s in range(0, T, chunk):
            ut = u[s: s + chunk]
            parts.append(net.features(ut, net.run(ut)))
            bar.update(ut.shape[0])
    return torch.cat(parts)


def fit(net: Reservoir, u: TensorLike, y: TensorLike, readout: Readout | None = None, *,
        washout: int = 0, reset: bool = True, chunk: int = 5000, progress: bool | None = None,
        log_dir: str | Path | None = None) -> Readout:  # fmt: skip
    """Fit ``readout`` (default ``Ridge(1e-6)``) on the states of ``u`` against ``y``, install it.

    Parameters
    ----------
    net : torchrc.Reservoir
        A single (unstacked) general-form reservoir with ``readout="after"``.
    u : (T, R) or (T,)
        Raw inputs.
    y : (T, O) or (T,)
        The targets (row ``t`` is what the output after input ``u[t]`` should be).
    readout : torchrc.readouts.Readout, optional
        Any readout (an online one makes one pass).
    washout : int
        Initial steps dropped once (the transient from the reset state), ``0 <= washout < T``.
    reset, chunk, progress, log_dir
        See ``collect``; ``progress=None`` shows a tqdm bar only for long series;
        ``log_dir`` writes the training NRMSE and the fit time to TensorBoard.

    Returns
    -------
    readout : the fitted readout (also installed in ``net``).
    """
    from torchrc.metrics import nrmse
    from torchrc.readouts import Ridge

    if net.stacked:
        raise DataError("fit trains one network: use select(k) on a stacked Reservoir")
    u = as_series(u, "u", net.n_inputs)
    y = as_series(y, "y", net.n_outputs)
    if y.shape[0] != u.shape[0]:
        raise DataError(f"u has {u.shape[0]} steps but y has {y.shape[0]}")
    washout = check_washout(washout, u.shape[0])
    readout = Ridge(1e-6) if readout is None else readout
    t0 = time.perf_counter()
    F = collect(net, u, reset=reset, chunk=chunk, progress=progress)
    readout.fit(F, y, washout=washout)
    net.set_readout(readout)
    if log_dir is not None:
        with Progress(0, "", False, log_dir) as log:
            log.scalar("fit/train_nrmse", nrmse(readout(F[washout:]), y[washout:]), 0)
            log.scalar("fit/seconds", time.perf_counter() - t0, 0)
    return readout


@torch.no_grad()
def predict(net: Reservoir, u: TensorLike, *, reset: bool = False) -> torch.Tensor:
    """The installed readout's outputs for a raw input series (one native run).

    Parameters
    ----------
    net : torchrc.Reservoir
        A reservoir with a readout (``rc.fit``, ``set_readout`` or an online rule).
    u : (T, R) or (T,)
        Raw inputs.
    reset : bool
        Start from ``net.reset_state()`` instead of continuing the state.

    Returns
    -------
    torch.Tensor
        (T, O) outputs.
    """
    u = as_series(u, "u", net.n_inputs)
    if reset:
        net.reset_state()
    return net(u.to(net.dtype))
