"""Backpropagation-decorrelation (BPDC), Steil 2004, for the output weights of a reservoir.

J. J. Steil, "Backpropagation-decorrelation: online recurrent learning with O(N) complexity",
Proc. IJCNN 2004, vol. 2, pp. 843-848. The paper (Rolf, Steil & Gienger 2010, section III, Table I)
uses it for the connections into the 15 output neurons: eta 0.25 -> 0.001, epsilon = 0.002.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch.optim import Optimizer

from torchrc.compat.torch import (
    has_step_hooks,
    run_own_step_hooks,
    tensor_version,
)
from torchrc.optim._hyper import all_finite, column, per_network, values
from torchrc.optim.applied import AppliedSteps

if TYPE_CHECKING:
    from collections.abc import Sequence

    from torchrc.reservoir.network import Reservoir

__all__ = ["BPDC", "bpdc_update_"]


def bpdc_update_(w: torch.Tensor, z: torch.Tensor, e: torch.Tensor, e_prev: torch.Tensor | None,
                 pre_mask: torch.Tensor, mask: torch.Tensor, lr: float, eps: float | torch.Tensor,
                 lr_scale: torch.Tensor | None = None, feedback: slice | None = None,
                 out_bias: torch.Tensor | None = None) -> None:  # fmt: skip
    r"""One BPDC update of the output rows ``w`` in place (the rule of ``BPDC``).

    Parameters
    ----------
    w : torch.Tensor
        ``(K, O, P)`` weights into the outputs (a view of the reservoir's ``weight``), updated
        in place.
    z : torch.Tensor
        ``(K, B, P)`` presynaptic vectors ``z(k)`` of the step.
    e : torch.Tensor
        ``(K, B, O)`` output errors ``e(k+1)``.
    e_prev : torch.Tensor or None
        ``(K, B, O)`` output errors ``e(k)`` of the previous step (None: 0).
    pre_mask : torch.Tensor
        ``(K, P, 1)`` float, 1 for presynaptic units wired to some output (the units of the
        norm).
    mask : torch.Tensor
        ``(K, O, P)`` float, present connections into the outputs.
    lr : float
        ``\eta``.
    eps : float or torch.Tensor
        ``\varepsilon``, one float or a ``(K, 1, 1)`` tensor.
    lr_scale : torch.Tensor or None
        ``(K, 1, 1)`` per-network multipliers of ``lr``.
    feedback : slice, optional
        Columns of the output->output weights in ``w``; with ``e_prev`` they add the
        backpropagated term ``sum_s w_is e_s(k)``.
    out_bias : torch.Tensor or None
        ``(K, O)``, the outputs' bias, updated in place as the weight of a constant unit ``z = 1`` (which
        then also counts in the norm).

    ``w <- (w - lr / B * sum_b (g z^T) / (||z||^2 + eps)) * mask`` with ``g = e(k+1) - W_oo e(k)``
    (mean over the batch ``B``).
    """
    g = e  # g = -gamma = e(k+1) - sum_s w_is f'(x_s(k)) e_s(k),  f' = 1 (linear outputs)
    if e_prev is not None and feedback is not None:
        g = e - torch.bmm(e_prev, w[:, :, feedback].transpose(1, 2))
    norm = torch.bmm(z * z, pre_mask).add_(eps)  # (K, B, 1): ||z(k)||^2 + eps
    if out_bias is not None:
        norm.add_(1.0)
    coef = g / norm
    if lr_scale is not None:  # per-network eta_k = lr * lr_scale_k
        coef.mul_(lr_scale)
    # w += eta / B * sum_b gamma^T z / norm   (mean over the batch), then re-apply the mask
    w.baddbmm_(coef.transpose(1, 2), z, alpha=-lr / z.shape[1])
    w.mul_(mask)
    if out_bias is not None:
        out_bias.sub_(coef.sum(1), alpha=lr / z.shape[1])


class BPDC(AppliedSteps, Optimizer):
    r"""BPDC on the connections into the output neurons of a ``Reservoir``.

    Discrete time (``\Delta t = 1``). For output neurons ``i, s \in O`` and every
    presynaptic unit ``j`` (inputs and neurons), with the errors recorded by the reservoir,

    .. math::

        e_s(k) &= x_s(k) - d_s(k) \\
        \gamma_i(k+1) &= \sum_{s \in O} w_{is}\, f'(x_s(k))\, e_s(k) \;-\; e_i(k+1) \\
        \Delta w_{ij}(k+1) &= \frac{\eta}{\lVert z(k) \rVert^2 + \varepsilon}\,
            z_j(k)\, \gamma_i(k+1)\, m_{ij}

    applied after step ``k \to k+1``, where

    * ``z(k) = [u_{enc}(k), y(k)]`` is the presynaptic vector that produced ``x(k+1)``
      (eq. 2); the inputs are part of it because input->output weights are adapted too;
    * ``\lVert z(k) \rVert^2 = \sum_{j \in P} z_j(k)^2`` runs over the presynaptic units
      ``P`` with at least one (present) connection into an output: the inputs, the reservoir
      neurons wired to an output, and the outputs themselves only when output->output
      connections exist (none in Table I);
    * ``f'(x_s) = 1`` because the output neurons are linear (a Fermi neuron would have
      ``f' = a\,y(1-y)``, but only outputs enter the sum); ``w_{is}`` are the
      output->output weights before the update, so with Table I (no output->output connections)
      ``\gamma_i = -e_i(k+1)`` and BPDC reduces to a normalised LMS step on the output rows;
    * ``m_{ij}`` is the connection mask: absent connections stay exactly zero.

    Sign: Steil 2004 writes ``\Delta w_{ij} = \frac{\eta}{\Delta t}\,
    \frac{f(x_j(k))}{\sum_s f(x_s(k))^2 + \varepsilon}\,\gamma_i(k+1)`` with
    ``\gamma_i = \sum_s ((1-\Delta t)\delta_{is} + \Delta t\, w_{is} f'(x_s(k)))
    e_s(k) - e_i(k+1)``,
    i.e. a *positive* ``\eta`` in front of ``\gamma`` (the ``-e_i(k+1)`` inside
    ``\gamma`` makes it descend): re-evaluating the step with the new weights gives
    ``x_i(k+1) \approx x_i(k+1) + \eta \gamma_i``, so the error ``e_i(k+1)`` shrinks by
    the factor ``(1 - \eta \lVert z \rVert^2 / (\lVert z \rVert^2 + \varepsilon))``.
    (A minus sign in front, as written in some summaries, would *increase* the error.)

    How the target arrives: pass it to the network step, ``reservoir.step(u, target=d)`` (or the
    hot-path ``reservoir.advance(u_enc, d)`` used by ``torchrc.reservoir.online``); the module records
    ``e(k+1)`` and keeps ``e(k)`` from the previous step (``None`` -> 0 after a reset or a step
    without target). ``step`` then reads ``Reservoir.last_step``.

    Batches: with a state batch ``B > 1`` (copies sharing the weights) the update is the mean of
    the per-copy updates. Stacked networks (``K``) are updated independently.

    Per-network hyper-parameters (a grid in one stacked run): ``eps`` may be one value per
    network, and ``lr_scale`` multiplies the (scheduled) ``lr`` per network, so network ``k``
    learns with ``\eta_k = \texttt{lr} \cdot \texttt{lr\_scale}_k`` and
    ``\varepsilon_k``. An ``ExponentialLR`` on ``lr`` thus scales every network's schedule
    alike. Stored in ``param_groups[0]`` as floats or tuples of ``K`` floats.

    The rule is ``bpdc_update_`` (``step`` applies it with PyTorch ops);
    ``torchrc.reservoir.online.run_epoch`` may instead run whole cycles in the fused kernel
    (``torchrc.reservoir.fused``), which reads this optimizer's ``lr``/``eps``/``lr_scale``
    (``per_network``), implements the same equations and reports with ``count_applied``.

    Parameters
    ----------
    reservoir : Reservoir
        The module whose rows into the outputs, ``weight[:, :O]`` (``w_out``, ``(K, O, R+N)``), are
        adapted. ``weight`` is the optimizer's only parameter; its other rows are never touched.
    lr : float
        ``\eta`` (Table I: 0.25 at the start, decayed to 0.001, e.g. with ``ExponentialLR``).
    eps : float or sequence of K floats
        ``\varepsilon`` regulariser of the normalisation (Table I: 0.002), > 0.
    lr_scale : sequence of K floats, optional
        Per-network multipliers of ``lr`` (>= 0); default 1 for all.
    """

    def __init__(self, reservoir: Reservoir, lr: float = 0.25,
                 eps: float | Sequence[float] = 0.002, *,
                 lr_scale: Sequence[float] | None = None) -> None:  # fmt: skip
        if not (lr >= 0.0 and math.isfinite(lr)):
            raise ValueError(f"BPDC learning rate must be finite and >= 0, got {lr}")
        if not hasattr(reservoir, "weight") or not hasattr(reservoir, "last_step"):
            raise ValueError(f"BPDC needs a torchrc Reservoir, got {type(reservoir).__name__}")
        K = reservoir.weight.shape[0]
        eps = per_network("BPDC eps", eps, K, 0.0, math.inf, open_lo=True)
        if lr_scale is not None:
            lr_scale = per_network("BPDC lr_scale", list(lr_scale), K, 0.0, math.inf)
        params = [reservoir.weight]
        if getattr(reservoir, "out_bias", None) is not None:
            params.append(reservoir.out_bias)
        super().__init__(params, {"lr": lr, "eps": eps, "lr_scale": lr_scale})
        self.reservoir = reservoir
        self._applied = None  # the StepTrace last applied (refuses to apply one twice)
        self._mask_key = None
        self._pre_mask = self._mask = None
        self._columns: dict = {}

    def per_network(self) -> tuple[list[float], list[float]]:
        """Per-network ``(lr_scale_k, eps_k)`` as two lists of K floats (for the fused kernel)."""
        group, K = self.param_groups[0], self.reservoir.weight.shape[0]
        return values(group.get("lr_scale") or 1.0, K), values(group["eps"], K)

    def _masks(self):
        """Cached float masks: units wired to an output (K, P, 1) and mask_out (K, O, P)."""
        res = self.reservoir
        full = res.mask
        key = (id(full), tensor_version(full), full.device, res.dtype)
        if key != self._mask_key:
            mask = full[:, : res.n_outputs]
            self._pre_mask = mask.any(dim=1).unsqueeze(-1).to(res.dtype)
            self._mask = mask.to(res.dtype)
            self._mask_key = key
        return self._pre_mask, self._mask

    def _step(self, closure=None):
        """Apply one BPDC update from the reservoir's last recorded step.

        Parameters
        ----------
        closure : callable, optional
            Called first (e.g. ``lambda: reservoir.step(u, target=d)``) to run the network step.

        Returns
        -------
        loss : 0-d tensor
            Mean squared output error ``mean(e(k+1)**2)`` of the step, before the update.
        """
        if closure is not None:
            with torch.enable_grad():
                closure()
        return self.update(True)

    step = run_own_step_hooks(_step)

    def check_finite(self, where: str) -> None:
        """Raise FloatingPointError if the output weights are non-finite.

        Parameters
        ----------
        where : str
            Which step, for the message (e.g. ``"update 12 (reservoir step 40)"``).

        Raises
        ------
        FloatingPointError
            NaN or inf in the rows into the outputs.
        """
        res = self.reservoir
        if not all_finite(res.weight[:, : res.n_outputs]):
            raise FloatingPointError(
                f"BPDC {where} made the output weights non-finite (lr="
                f"{self.param_groups[0]['lr']:g}): the learning rate is too large or the network "
                "diverged"
            )

    def native_terms(self) -> tuple[float, np.ndarray, np.ndarray] | None:
        """The terms of one update for a native kernel that applies it itself.

        ``Reservoir.step(u, target=d, learn=(bpdc, ...))`` runs the step and this update in one
        kernel call, then records it with ``count_applied(trace, 1)`` (the step count and the
        refusal of a second ``step()`` on that trace are those of ``step()``).

        Returns
        -------
        tuple[float, numpy.ndarray, numpy.ndarray] or None
            ``(lr, eps (K,), lr_scale (K,))`` float64, read from ``param_groups`` now; None
            when the update must go through ``step()``: step hooks registered, more than one
            parameter group or parameter (``out_bias``), a learning rate that is not a real
            number.
        """
        groups = self.param_groups
        group = groups[0]
        params = group["params"]
        lr = group["lr"]
        if len(groups) != 1 or len(params) != 1 or params[0] is not self.reservoir.weight \
                or not isinstance(lr, (float, int)) or has_step_hooks(self):
            return None
        key = (group["eps"], group.get("lr_scale"), self.reservoir.weight.shape[0])
        cols = self._columns.get(key)
        if cols is None:
            scale, eps = self.per_network()
            cols = self._columns[key] = (np.array(eps, dtype=np.float64),
                                         np.array(scale, dtype=np.float64))
        return float(lr), cols[0], cols[1]

    def _native(self, tr, group, weight):
        """The update in the native kernel (same rule, ``bpdc_update_``) when the step ran
        there (``tr.result``) and the reservoir has a plan. Returns the sum of the squared
        errors of the step divided by their number (a 0-d array), or None: use PyTorch ops."""
        result = tr.result
        if result is None or len(group["params"]) > 1:
            return None
        res = self.reservoir
        plan = res.fused_plan()
        if plan is None or weight is not res.weight:
            return None
        key = (group["eps"], group.get("lr_scale"), plan.K)  # as native_terms
        cols = self._columns.get(key)
        if cols is None:
            scale, eps = self.per_network()
            cols = self._columns[key] = (np.array(eps, dtype=np.float64),
                                         np.array(scale, dtype=np.float64))
        e, e_prev = tr.err_arrays()
        use_prev = e_prev is not None and res.has_output_feedback
        # the kernel writes rows :O through numpy (no version bump): the plan's layout of the
        # fixed rows stays valid, nothing to tell the reservoir
        finite, sq = plan.bpdc(result, e, e_prev if use_prev else None, use_prev,
                               float(group["lr"]), *cols)  # fmt: skip
        if not finite:
            self.check_finite(f"update {self.state[weight]['step']} (reservoir step {tr.index})")
        return np.array(sq / e.size, dtype=e.dtype)  # 0-d: mean(e**2) in the weights' dtype

    def update(self, return_loss: bool = False) -> torch.Tensor | None:
        """The update itself: what ``step`` runs, minus the closure and Optimizer hooks.

        Parameters
        ----------
        return_loss : bool
            Return the step's loss (else None).

        Returns
        -------
        torch.Tensor or None
            0-d, ``mean(e(k+1)**2)`` of the step before the update, with ``return_loss``.

        Raises
        ------
        RuntimeError
            No reservoir step with a target yet, or a second update for the same step.
        FloatingPointError
            The update made the output weights non-finite.
        """
        res = self.reservoir
        tr = res.last_step
        if tr is None or not tr.has_err():
            raise RuntimeError(
                "BPDC.step() needs a reservoir step with a target: "
                "call reservoir.step(u, target=d) first"
            )
        group = self.param_groups[0]
        weight = group["params"][0]
        state = self.state[weight]
        if tr is self._applied:  # not in self.state: must not survive a state_dict round trip
            raise RuntimeError("BPDC.step() called twice for the same reservoir step")
        self._applied = tr
        state["step"] = state.get("step", 0) + 1
        loss = self._native(tr, group, weight)
        if loss is not None:
            return torch.from_numpy(loss) if return_loss else None
        with torch.no_grad():
            return self._torch_update(tr, group, weight, state, return_loss)

    def _torch_update(self, tr, group, weight, state, return_loss: bool):
        """``bpdc_update_`` with PyTorch ops (any device, dtype, batch)."""
        res = self.reservoir

        pre_mask, mask = self._masks()
        z, e = tr.pre, tr.err  # (K, B, P), (K, B, O)
        feedback = None
        if res.has_output_feedback:
            R, O = res.n_inputs, res.n_outputs
            feedback = slice(R, R + O)
        eps, scale = group["eps"], group.get("lr_scale")
        if isinstance(eps, tuple):
            eps = column(eps, z, self._columns, "eps")
        if scale is not None:
            scale = column(scale, z, self._columns, "lr_scale")
        version = tensor_version(weight)
        w = weight[:, : res.n_outputs]  # (K, O, P) view: the rows into the outputs
        out_bias = group["params"][1] if len(group["params"]) > 1 else None
        bpdc_update_(w, z, e, tr.err_prev, pre_mask, mask, group["lr"], eps, scale, feedback,
                     out_bias)  # fmt: skip
        res.outputs_updated(version)  # only rows :O changed: the fixed rows' layout stays valid
        self.check_finite(f"update {state['step']} (reservoir step {tr.index})")
        return e.square().mean() if return_loss else None
