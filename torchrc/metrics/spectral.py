"""Spectral radius of a recurrent matrix and the effective radius of a leaky reservoir.

    rho(W)                       = max_i |lambda_i(W)|
    rho_eff(W, a, g)             = rho((1 - a) I + a diag(g) W)

The second is the radius of the Jacobian of the leaky state update
``y(k+1) = (1 - a) y(k) + a f(g W y(k) + ...)`` at a point where ``f' = 1`` (tanh or identity
units around zero activity): below 1 the linearised reservoir forgets its initial state.
"""

from __future__ import annotations

import torch

__all__ = ["effective_spectral_radius", "spectral_radius"]


def spectral_radius(w: torch.Tensor) -> torch.Tensor:
    """Spectral radius ``max |eig(w)|`` of square matrices (computed in float64).

    Parameters
    ----------
    w : torch.Tensor
        ``(..., M, M)`` square matrices.

    Returns
    -------
    torch.Tensor
        ``(...)`` float64, the radius of each matrix.

    Raises
    ------
    ValueError
        ``w`` is not a (batch of) square matrix.
    """
    w = torch.as_tensor(w)
    if w.ndim < 2 or w.shape[-1] != w.shape[-2]:
        raise ValueError(f"w must be square (..., M, M), got {tuple(w.shape)}")
    return torch.linalg.eigvals(w.to(torch.float64)).abs().amax(dim=-1)


def effective_spectral_radius(w: torch.Tensor, leak_rate: float = 1.0,
                              gain: torch.Tensor | None = None) -> torch.Tensor:
    """``rho((1 - a) I + a diag(g) W)`` of ``w (M, M)`` (float64, 0-d tensor).

    Parameters
    ----------
    w : torch.Tensor
        ``(M, M)`` recurrent weights.
    leak_rate : float
        The leak rate ``a`` in (0, 1].
    gain : torch.Tensor or None
        ``(M,)`` per-neuron gains ``g`` (default 1).

    Returns
    -------
    torch.Tensor
        0-d float64, the effective spectral radius.

    Raises
    ------
    ValueError
        ``w`` not square, or ``leak_rate`` outside (0, 1].
    """
    w = torch.as_tensor(w).to(torch.float64)
    if w.ndim != 2 or w.shape[0] != w.shape[1]:
        raise ValueError(f"w must be a square (M, M) matrix, got {tuple(w.shape)}")
    if not (0.0 < leak_rate <= 1.0):
        raise ValueError(f"leak_rate must lie in (0, 1], got {leak_rate}")
    if gain is not None:
        w = torch.as_tensor(gain).to(torch.float64).unsqueeze(1) * w
    m = leak_rate * w + (1.0 - leak_rate) * torch.eye(w.shape[0], dtype=torch.float64)
    return spectral_radius(m)
