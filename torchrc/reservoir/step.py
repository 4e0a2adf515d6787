"""Eqs. (2)-(4) of the paper as small pure functions on tensors (the PyTorch reference path).

Dynamics (discrete time)::

    x(k+1) = W_net y(k) + W_in u(k)          (2)
    y(k)   = f(x(k))                          (3)
    y_i    = 1 / (1 + exp(-a_i x_i - b_i))    (4)  reservoir neurons (parametrised Fermi function)
    y_i    = x_i                                   output neurons (linear)

With ``weight = [W_in | W_net]`` ``(N, P)`` acting on the presynaptic vector
``z(k) = [u_enc(k), y(k)] = [u_enc(k), x_O(k), y_res(k)]`` (``P = R + N``; the first ``O`` of
the ``N`` neurons are the linear outputs), eq. (2) is ``x(k+1) = weight @ z(k)``.

Used by :class:`torchrc.reservoir.Reservoir` (its PyTorch path) and by the ESN baseline's
teacher forcing (``baselines/esn.py``), which clamps the fed-back outputs ``x_O`` to targets.
The compiled kernel (:mod:`torchrc.reservoir.native`) implements the same equations.
"""

from __future__ import annotations

import torch

__all__ = ["activate", "esn_step", "fermi", "fermi_fused", "net_input", "presynaptic", "step"]


def presynaptic(u_enc: torch.Tensor, x_out: torch.Tensor, y_res: torch.Tensor) -> torch.Tensor:
    """``z(k) = [u_enc(k), x_O(k), y_res(k)]``: ``(..., R), (..., O), (..., M) -> (..., P)``."""
    return torch.cat((u_enc, x_out, y_res), dim=-1)


def net_input(z: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """Eq. (2), ``x(k+1) = weight @ z(k)``.

    ``z (P,)`` with ``weight (N, P)`` -> ``(N,)`` (one vector, a matrix-vector product), or
    ``z (K, B, P)`` with ``weight (K, N, P)`` -> ``(K, B, N)`` (K networks x B states, one ``bmm``).
    """
    if z.ndim == 1:
        return weight @ z
    return torch.bmm(z, weight.transpose(1, 2))


def fermi(x: torch.Tensor, gain: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    """Eq. (4), ``y = 1 / (1 + exp(-(a x + b)))`` (gain ``a`` and bias ``b`` broadcast to ``x``)."""
    return torch.sigmoid(gain * x + bias)


def fermi_fused(x: torch.Tensor, gain: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    """Eq. (4) as one fused multiply-add (``addcmul``) and an in-place sigmoid: the step's form.

    Equal to :func:`fermi` up to the rounding of ``a x + b`` (the fused op may round once where
    :func:`fermi` rounds twice); each caller keeps the form it was validated with, so results stay
    bitwise what they were.
    """
    return torch.addcmul(bias, gain, x).sigmoid_()


def step(
    u_enc: torch.Tensor,
    x_out: torch.Tensor,
    y_res: torch.Tensor,
    weight: torch.Tensor,
    gain: torch.Tensor,
    bias: torch.Tensor,
):
    """One step ``k -> k+1`` of eqs. (2)-(4) for ``K`` networks x ``B`` states.

    Parameters
    ----------
    u_enc : (K, B, R) or (B, R)
        Encoded inputs ``u_enc(k)``; ``(B, R)`` is shared by all networks.
    x_out : (K, B, O)
        Output activations ``x_O(k)``.
    y_res : (K, B, M)
        Reservoir activities ``y_res(k)``.
    weight : (K, N, P)
        ``[W_in | W_net]``, rows ``[outputs | reservoir]``.
    gain, bias : (K, M)
        ``a``, ``b`` of eq. (4).

    Returns
    -------
    z : (K, B, P)
        The presynaptic vector ``z(k)``.
    out : (K, B, O)
        ``x_O(k+1)`` (linear outputs).
    x_res, y_res : (K, B, M)
        ``x(k+1)`` and ``f(x(k+1))`` of the reservoir neurons.
    """
    if u_enc.ndim == 2:
        u_enc = u_enc.expand(x_out.shape[0], x_out.shape[1], u_enc.shape[1])
    z = presynaptic(u_enc, x_out, y_res)
    x = net_input(z, weight)
    O = x_out.shape[2]
    out, x_res = x[..., :O], x[..., O:]
    return z, out, x_res, fermi_fused(x_res, gain.unsqueeze(1), bias.unsqueeze(1))


def activate(x: torch.Tensor, gain: torch.Tensor, bias: torch.Tensor, activation: str
             ) -> torch.Tensor:
    """``f(a x + b)`` for ``activation`` in "logistic" (eq. 4), "tanh", "identity"."""
    v = torch.addcmul(bias, gain, x)
    if activation == "logistic":
        return v.sigmoid_()
    if activation == "tanh":
        return v.tanh_()
    return v


def esn_step(
    u_enc: torch.Tensor,
    x_out: torch.Tensor,
    y_res: torch.Tensor,
    weight: torch.Tensor,
    gain: torch.Tensor,
    bias: torch.Tensor,
    out_bias: torch.Tensor | None,
    leak: float,
    activation: str,
    readout_after: bool,
):
    """One step of the general (echo-state) form for ``K`` networks x ``B`` states::

        z(k)    = [u_enc(k), y_O(k), y(k)]
        x(k+1)  = W_res z(k)                                   (net input, before gain/bias)
        y(k+1)  = (1 - a) y(k) + a f(g * x(k+1) + b)           (leaky integration, a = leak)
        y_O(k+1) = W_out z' + b_out,  z' = [u_enc(k), y_O(k), y(k+1)]   (readout "after")
                                      z' = z(k)                          (readout "before")

    Shapes as :func:`step`; ``out_bias`` (K, O) or None. Returns ``(z', out, x_res, y_res)``:
    ``z'`` is what the outputs read (what BPDC, RLS and LMS adapt on).
    """
    if u_enc.ndim == 2:
        u_enc = u_enc.expand(x_out.shape[0], x_out.shape[1], u_enc.shape[1])
    z = presynaptic(u_enc, x_out, y_res)
    O = x_out.shape[2]
    w_out, w_res = weight[:, :O], weight[:, O:]
    x_res = net_input(z, w_res)
    y_new = activate(x_res, gain.unsqueeze(1), bias.unsqueeze(1), activation)
    if leak != 1.0:
        y_new = torch.lerp(y_res, y_new, leak)
    if readout_after:
        z = presynaptic(u_enc, x_out, y_new)
    out = net_input(z, w_out)
    if out_bias is not None:
        out = out + out_bias.unsqueeze(1)
    return z, out, x_res, y_new
