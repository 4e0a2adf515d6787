"""Eqs. (2)-(4) of the paper as small pure functions on tensors (the PyTorch reference path).

Dynamics (discrete time)::

    x(k+1) = W_net y(k) + W_in u(k)          (2)
    y(k)   = f(x(k))                          (3)
    y_i    = 1 / (1 + exp(-a_i x_i - b_i))    (4)  reservoir neurons (parametrised Fermi function)
    y_i    = x_i                                   output neurons (linear)

With ``weight = [W_in | W_net]`` ``(N, P)`` acting on the presynaptic vector
``z(k) = [u_enc(k), y(k)] = [u_enc(k), x_O(k), y_res(k)]`` (``P = R + N``; the first ``O`` of
the ``N`` neurons are the linear outputs), eq. (2) is ``x(k+1) = weight @ z(k)``.

Used by ``torchrc.reservoir.Reservoir`` (its PyTorch path) and by the ESN baseline's
teacher forcing (``baselines/esn.py``), which clamps the fed-back outputs ``x_O`` to targets.
The compiled kernel (``torchrc.reservoir.native``) implements the same equations.
"""

from __future__ import annotations

import torch

__all__ = ["activate", "esn_step", "fermi", "fermi_fused", "net_input", "presynaptic", "step"]


def presynaptic(u_enc: torch.Tensor, x_out: torch.Tensor, y_res: torch.Tensor) -> torch.Tensor:
    """The presynaptic vector ``z(k) = [u_enc(k), x_O(k), y_res(k)]``.

    Parameters
    ----------
    u_enc : torch.Tensor
        ``(..., R)`` encoded inputs.
    x_out : torch.Tensor
        ``(..., O)`` output activations.
    y_res : torch.Tensor
        ``(..., M)`` reservoir activities.

    Returns
    -------
    torch.Tensor
        ``(..., P)``, ``P = R + O + M``.
    """
    return torch.cat((u_enc, x_out, y_res), dim=-1)


def net_input(z: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """Eq. (2), ``x(k+1) = weight @ z(k)``.

    Parameters
    ----------
    z : torch.Tensor
        ``(P,)`` (one vector, a matrix-vector product) or ``(K, B, P)`` (K networks x B
        states, one ``bmm``).
    weight : torch.Tensor
        ``(N, P)`` with a 1-D ``z``, else ``(K, N, P)``.

    Returns
    -------
    torch.Tensor
        ``(N,)`` or ``(K, B, N)``.
    """
    if z.ndim == 1:
        return weight @ z
    return torch.bmm(z, weight.transpose(1, 2))


def fermi(x: torch.Tensor, gain: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    """Eq. (4), ``y = 1 / (1 + exp(-(a x + b)))``.

    Parameters
    ----------
    x : torch.Tensor
        Net inputs.
    gain : torch.Tensor
        Gains ``a``, broadcast to ``x``.
    bias : torch.Tensor
        Biases ``b``, broadcast to ``x``.

    Returns
    -------
    torch.Tensor
        The activities, shaped as ``x``.
    """
    return torch.sigmoid(gain * x + bias)


def fermi_fused(x: torch.Tensor, gain: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    """Eq. (4) as one fused multiply-add (``addcmul``) and an in-place sigmoid: the step's form.

    Equal to ``fermi`` up to the rounding of ``a x + b`` (the fused op may round once where
    ``fermi`` rounds twice); each caller keeps the form it was validated with, so results stay
    bitwise what they were.

    Parameters
    ----------
    x : torch.Tensor
        Net inputs.
    gain : torch.Tensor
        Gains ``a``, broadcast to ``x``.
    bias : torch.Tensor
        Biases ``b``, broadcast to ``x``.

    Returns
    -------
    torch.Tensor
        The activities, shaped as ``x``.
    """
    return torch.addcmul(bias, gain, x).sigmoid_()


def step(
    u_enc: torch.Tensor,
    x_out: torch.Tensor,
    y_res: torch.Tensor,
    weight: torch.Tensor,
    gain: torch.Tensor,
    bias: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """One step ``k -> k+1`` of eqs. (2)-(4) for ``K`` networks x ``B`` states.

    Parameters
    ----------
    u_enc : torch.Tensor
        ``(K, B, R)`` or ``(B, R)`` encoded inputs ``u_enc(k)``; ``(B, R)`` is shared by all
        networks.
    x_out : torch.Tensor
        ``(K, B, O)`` output activations ``x_O(k)``.
    y_res : torch.Tensor
        ``(K, B, M)`` reservoir activities ``y_res(k)``.
    weight : torch.Tensor
        ``(K, N, P)``, ``[W_in | W_net]``, rows ``[outputs | reservoir]``.
    gain : torch.Tensor
        ``(K, M)``, ``a`` of eq. (4).
    bias : torch.Tensor
        ``(K, M)``, ``b`` of eq. (4).

    Returns
    -------
    z : torch.Tensor
        ``(K, B, P)``, the presynaptic vector ``z(k)``.
    out : torch.Tensor
        ``(K, B, O)``, ``x_O(k+1)`` (linear outputs).
    x_res : torch.Tensor
        ``(K, B, M)``, ``x(k+1)`` of the reservoir neurons.
    y_res : torch.Tensor
        ``(K, B, M)``, ``f(x(k+1))`` of the reservoir neurons.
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
    """The activation ``f(a x + b)``.

    Parameters
    ----------
    x : torch.Tensor
        Net inputs.
    gain : torch.Tensor
        Gains ``a``, broadcast to ``x``.
    bias : torch.Tensor
        Biases ``b``, broadcast to ``x``.
    activation : str
        "logistic" (eq. 4), "tanh" or "identity" (any other name).

    Returns
    -------
    torch.Tensor
        The activities, shaped as ``x``.
    """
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
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """One step of the general (echo-state) form for ``K`` networks x ``B`` states::

        z(k)    = [u_enc(k), y_O(k), y(k)]
        x(k+1)  = W_res z(k)                                   (net input, before gain/bias)
        y(k+1)  = (1 - a) y(k) + a f(g * x(k+1) + b)           (leaky integration, a = leak)
        y_O(k+1) = W_out z' + b_out,  z' = [u_enc(k), y_O(k), y(k+1)]   (readout "after")
                                      z' = z(k)                          (readout "before")

    Parameters
    ----------
    u_enc : torch.Tensor
        ``(K, B, R)`` or ``(B, R)`` encoded inputs (as ``step``).
    x_out : torch.Tensor
        ``(K, B, O)`` outputs ``y_O(k)``.
    y_res : torch.Tensor
        ``(K, B, M)`` reservoir activities ``y(k)``.
    weight : torch.Tensor
        ``(K, N, P)``, rows ``[W_out | W_res]``.
    gain : torch.Tensor
        ``(K, M)`` gains ``g``.
    bias : torch.Tensor
        ``(K, M)`` biases ``b``.
    out_bias : torch.Tensor or None
        ``(K, O)`` output bias ``b_out``.
    leak : float
        The leak rate ``a``.
    activation : str
        "logistic", "tanh" or "identity".
    readout_after : bool
        The outputs read the new state (readout "after"), else the old one.

    Returns
    -------
    z : torch.Tensor
        ``(K, B, P)``, ``z'``: what the outputs read (what BPDC, RLS and LMS adapt on).
    out : torch.Tensor
        ``(K, B, O)``, ``y_O(k+1)``.
    x_res : torch.Tensor
        ``(K, B, M)``, the net input ``x(k+1)``.
    y_res : torch.Tensor
        ``(K, B, M)``, ``y(k+1)``.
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
