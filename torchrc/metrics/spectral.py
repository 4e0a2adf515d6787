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
    """``max |eig(w)|`` of square matrices ``(..., M, M)`` (computed in float64) -> ``(...)``."""
    w = torch.as_tensor(w)
    if w.ndim < 2 or w.shape[-1] != w.shape[-2]:
        raise ValueError(f"w must be square (..., M, M), got {tuple(w.shape)}")
    return torch.linalg.eigvals(w.to(torch.float64)).abs().amax(dim=-1)


def effective_spectral_radius(w: torch.Tensor, leak_rate: float = 1.0,
                              gain: torch.Tensor | None = None) -> torch.Tensor:
    """``rho((1 - a) I + a diag(g) W)`` of ``w (M, M)`` (float64, 0-d tensor).

    Parameters
    ----------
    w : (M, M) recurrent weights.
    leak_rate : ``a`` in (0, 1].
    gain : (M,) per-neuron gains ``g`` (default 1).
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
