"""Sizes and named views of a reservoir's ``weight`` and ``mask`` (a mixin of ``Reservoir``).

``weight = [W_in | W_net]`` ``(K, N, P)``, rows ``[outputs (O) | reservoir (M)]``, columns
``[inputs (R) | outputs (O) | reservoir (M)]``; ``mask`` (same shape, bool) marks present
connections. Every view shares storage with ``weight``/``mask``.
"""

from __future__ import annotations

import torch

__all__ = ["ReservoirViews"]


class ReservoirViews:
    """Sizes ``K, N`` and views ``W_in, W_net, w_out, w_res, mask_out, mask_res`` (see module
    docstring); needs ``weight``, ``mask``, ``seeds``, ``sparseness``, ``n_inputs``,
    ``n_outputs``, ``n_reservoir``."""

    @property
    def n_networks(self) -> int:
        """``K``, the number of independent networks held."""
        return len(self.seeds)

    @property
    def n_neurons(self) -> int:
        """``N = O + M``."""
        return self.n_outputs + self.n_reservoir

    @property
    def dtype(self) -> torch.dtype:
        """The dtype of the parameters."""
        return self.weight.dtype

    @property
    def device(self) -> torch.device:
        """The device of the parameters."""
        return self.weight.device

    @property
    def has_output_feedback(self) -> bool:
        """Whether output->output connections exist (then BPDC's backpropagated term is used)."""
        return self.sparseness["output_output"] > 0

    @property
    def W_in(self) -> torch.Tensor:
        """``(K, N, R)`` input weights of eq. (2) (a view of ``weight``)."""
        return self.weight[..., : self.n_inputs]

    @property
    def W_net(self) -> torch.Tensor:
        """``(K, N, N)`` neuron-to-neuron weights of eq. (2) (a view); [outputs, reservoir]."""
        return self.weight[..., self.n_inputs :]

    @property
    def w_out(self) -> torch.Tensor:
        """``(K, O, P)`` weights into the outputs (a view of ``weight``; what BPDC adapts)."""
        return self.weight[:, : self.n_outputs]

    @property
    def w_res(self) -> torch.Tensor:
        """``(K, M, P)`` fixed weights into the reservoir (a view of ``weight``)."""
        return self.weight[:, self.n_outputs :]

    @property
    def mask_out(self) -> torch.Tensor:
        """``(K, O, P)`` present connections into the outputs (a view of ``mask``)."""
        return self.mask[:, : self.n_outputs]

    @property
    def mask_res(self) -> torch.Tensor:
        """``(K, M, P)`` present connections into the reservoir (a view of ``mask``)."""
        return self.mask[:, self.n_outputs :]
