"""Intrinsic plasticity (IP) for Fermi reservoir neurons, exponential target distribution.

J. Triesch, "A gradient rule for the plasticity of a neuron's intrinsic excitability", ICANN 2005
(and NIPS 17); J. J. Steil, "Online reservoir adaptation by intrinsic plasticity for
backpropagation-decorrelation and echo state learning", Neural Networks 20(3), 2007. The paper
(section III, Table I) uses eta 0.025 -> 0.0001 and mean mu = 0.1.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch.optim import Optimizer

from torchrc.compat.torch import has_step_hooks, run_own_step_hooks
from torchrc.optim._hyper import all_finite, per_network, values
from torchrc.optim.applied import AppliedSteps

if TYPE_CHECKING:
    from collections.abc import Sequence

    from torchrc.reservoir.network import Reservoir

__all__ = ["IntrinsicPlasticity", "ip_gaussian_update_", "ip_update_"]


def ip_update_(a: torch.Tensor, b: torch.Tensor, x: torch.Tensor, y: torch.Tensor, lr: float,
               h: float | torch.Tensor, c: torch.Tensor, inv_mu: float | torch.Tensor,
               lr_scale: torch.Tensor | None, a_min: float, a_max: float,
               b_max: float) -> None:  # fmt: skip
    """One IP update of gain ``a`` and bias ``b`` in place (the rule of ``IntrinsicPlasticity``).

    ``Delta b = eta ((y - h)^2 / mu + c)`` (``= eta (1 - (2 + 1/mu) y + y^2 / mu)``),
    ``Delta a = eta / a + x Delta b``, the mean over the batch ``B`` applied; then ``a`` is
    clamped to ``[a_min, a_max]`` and ``b`` to ``[-b_max, b_max]``.

    Parameters
    ----------
    a : torch.Tensor
        ``(K, M)`` gains, updated in place.
    b : torch.Tensor
        ``(K, M)`` biases, updated in place.
    x : torch.Tensor
        ``(K, B, M)`` net inputs of the step.
    y : torch.Tensor
        ``(K, B, M)`` activities of the step.
    lr : float
        The learning rate ``eta``.
    h : float or torch.Tensor
        ``mu + 1/2`` (``IntrinsicPlasticity.constants``): a float (one mu) or ``(K, 1, 1)``
        (one mu per network).
    c : torch.Tensor
        ``1 - h^2 / mu``: 0-d (one mu) or ``(K, 1, 1)``.
    inv_mu : float or torch.Tensor
        ``1 / mu``: a float (one mu) or ``(K, 1, 1)``.
    lr_scale : torch.Tensor or None
        ``(K, 1)`` per-network multipliers of ``lr``.
    a_min : float
        Lower bound of the gains.
    a_max : float
        Upper bound of the gains.
    b_max : float
        Bound of the biases' magnitude.
    """
    # Delta b / eta = 1 - (2 + 1/mu) y + y^2/mu = (y - h)^2 / mu + c,
    # with h = mu + 1/2 and c = 1 - h^2/mu (two tensor ops instead of four)
    t = torch.sub(y, h)
    if isinstance(inv_mu, float):
        q = torch.addcmul(c, t, t, value=inv_mu)
    else:  # one mu per network: (K, 1, 1) constants
        q = torch.addcmul(c, t * inv_mu, t)
    qa = torch.addcmul(a.reciprocal().unsqueeze(1), x, q)  # Delta a / eta = 1/a + x Delta b / eta
    if q.shape[1] == 1:
        q, qa = q.squeeze(1), qa.squeeze(1)
    else:
        q, qa = q.mean(1), qa.mean(1)
    if lr_scale is not None:  # per-network eta_k = lr * lr_scale_k
        q, qa = q * lr_scale, qa * lr_scale
    a.add_(qa, alpha=lr).clamp_(a_min, a_max)
    b.add_(q, alpha=lr).clamp_(-b_max, b_max)


def ip_gaussian_update_(a: torch.Tensor, b: torch.Tensor, x: torch.Tensor, y: torch.Tensor,
                        lr: float, mu: float, sigma: float, a_min: float, a_max: float,
                        b_max: float) -> None:  # fmt: skip
    """One IP update of ``a``, ``b`` in place for tanh units and a Gaussian target.

    The target is ``N(mu, sigma^2)`` (Schrauwen et al. 2008); the mean over the batch ``B`` is
    applied::

        Delta b = -eta (-mu / sigma^2 + y / sigma^2 (2 sigma^2 + 1 - y^2 + mu y))
        Delta a = eta / a + x Delta b

    then ``a`` clamped to ``[a_min, a_max]``, ``b`` to ``[-b_max, b_max]``.

    Parameters
    ----------
    a : torch.Tensor
        ``(K, M)`` gains, updated in place.
    b : torch.Tensor
        ``(K, M)`` biases, updated in place.
    x : torch.Tensor
        ``(K, B, M)`` net inputs of the step.
    y : torch.Tensor
        ``(K, B, M)`` activities of the step.
    lr : float
        The learning rate ``eta``.
    mu : float
        Mean of the target distribution.
    sigma : float
        Standard deviation of the target distribution.
    a_min : float
        Lower bound of the gains.
    a_max : float
        Upper bound of the gains.
    b_max : float
        Bound of the biases' magnitude.
    """
    s2 = sigma * sigma
    q = (mu - y * (2.0 * s2 + 1.0 - y * y + mu * y)) / s2  # Delta b / eta
    qa = a.reciprocal().unsqueeze(1) + x * q
    a.add_(qa.mean(1), alpha=lr).clamp_(a_min, a_max)
    b.add_(q.mean(1), alpha=lr).clamp_(-b_max, b_max)


class IntrinsicPlasticity(AppliedSteps, Optimizer):
    r"""IP on the gain ``a`` and bias ``b`` of the reservoir neurons, eq. (4).

    For every reservoir neuron with activity ``y = f(x) = 1/(1 + \exp(-a x - b))``, where
    ``x`` is the net input *before* gain and bias (eq. 2), one stochastic-gradient step towards
    an exponential output distribution of mean ``\mu`` (minimum KL divergence, Triesch 2005):

    .. math::

        \Delta b &= \eta \left(1 - \left(2 + \tfrac{1}{\mu}\right) y + \tfrac{y^2}{\mu}\right) \\
        \Delta a &= \tfrac{\eta}{a} + x\, \Delta b

    with ``x = x(k+1)``, ``y = y(k+1)`` of the reservoir's last step and the old ``a``;
    then ``a \leftarrow a + \Delta a``, ``b \leftarrow b + \Delta b``. Output neurons are
    linear and not adapted. With a state batch ``B > 1`` the mean over the batch is applied;
    stacked networks are updated independently.

    Numerical guard: after each update ``a`` is clamped to ``[a_min, a_max]`` (positive, finite;
    the ``\eta/a`` term pushes small gains up, the clamp catches a large negative
    ``x \Delta b``) and ``b`` to ``[-b_max, b_max]``.

    Per-network hyper-parameters (a grid in one stacked run): ``mu`` may be one value per network
    and ``lr_scale`` multiplies the (scheduled) ``lr`` per network (network ``k`` uses
    ``\eta_k = \texttt{lr} \cdot \texttt{lr\_scale}_k``, ``\mu_k``); stored in
    ``param_groups[0]`` as floats or tuples of ``K`` floats. The rule is ``ip_update_``; the
    fused kernel (``torchrc.reservoir.fused``, used by
    ``torchrc.reservoir.online.run_epoch``) reads the hyper-parameters through
    ``per_network``, implements the same update and reports with ``count_applied``.

    Parameters
    ----------
    reservoir : Reservoir
        Its ``gain`` and ``bias`` ``(K, M)`` are the parameters of this optimizer.
    lr : float
        ``\eta`` (Table I: 0.025 at the start, decayed to 0.0001).
    mu : float or sequence of K floats
        Mean of the target exponential distribution (Table I: 0.1), in (0, 1).
    a_min, a_max, b_max : float
        Clamp bounds (defaults 1e-3, 1e3, 1e3).
    lr_scale : sequence of K floats, optional
        Per-network multipliers of ``lr`` (>= 0); default 1 for all.
    target : "exponential", "gaussian" or None
        The target distribution: exponential for logistic units (above), Gaussian
        ``N(mu, sigma^2)`` for tanh units (``ip_gaussian_update_``, Schrauwen et al. 2008);
        None picks it from the reservoir's activation.
    sigma : float
        Standard deviation of the Gaussian target (default 0.2); ``mu`` is then its mean (any
        finite value, e.g. 0).
    """

    def __init__(
        self,
        reservoir: Reservoir,
        lr: float = 0.025,
        mu: float | Sequence[float] | None = None,
        a_min: float = 1e-3,
        a_max: float = 1e3,
        b_max: float = 1e3,
        *,
        lr_scale: Sequence[float] | None = None,
        target: str | None = None,
        sigma: float = 0.2,
    ) -> None:
        if not (lr >= 0.0 and math.isfinite(lr)):
            raise ValueError(f"IP learning rate must be finite and >= 0, got {lr}")
        cfg = getattr(reservoir, "config", None)
        act = cfg.activation if cfg is not None else "logistic"
        if target is None:
            target = {"logistic": "exponential", "tanh": "gaussian"}.get(act)
            if target is None:
                raise ValueError(f"IntrinsicPlasticity has no rule for {act!r} units")
        if target not in ("exponential", "gaussian"):
            raise ValueError(f"IP target must be 'exponential' or 'gaussian', got {target!r}")
        need = "logistic" if target == "exponential" else "tanh"
        if act != need:
            raise ValueError(f"the {target} IP rule is for {need} units, the reservoir has {act}")
        if cfg is not None and cfg.leak_rate != 1.0:
            raise ValueError("IntrinsicPlasticity needs leak_rate=1 (it adapts f(g x + b) from "
                             "the unit's own output)")
        self.target = target
        if target == "gaussian":
            mu = 0.0 if mu is None else mu
            if not (math.isfinite(sigma) and sigma > 0):
                raise ValueError(f"IP sigma must be finite and > 0, got {sigma}")
            if not (isinstance(mu, (int, float)) and math.isfinite(mu)):
                raise ValueError(f"IP mean mu must be one finite float for the Gaussian rule, "
                                 f"got {mu!r}")
            if lr_scale is not None:
                raise ValueError("lr_scale is only supported by the exponential rule")
            defaults = {"lr": lr, "mu": float(mu), "sigma": float(sigma), "a_min": a_min,
                        "a_max": a_max, "b_max": b_max, "lr_scale": None}  # fmt: skip
            super().__init__([reservoir.gain, reservoir.bias], defaults)
            self.reservoir = reservoir
            self._applied = None
            self._const_key = self._const = self._hyper = None
            return
        mu = 0.1 if mu is None else mu
        K = reservoir.gain.shape[0] if hasattr(reservoir, "gain") else 1
        try:
            mu = per_network("IP mean mu", mu, K, 0.0, 1.0, open_lo=True)
        except ValueError as exc:
            raise ValueError(f"{exc} (mu must lie in (0, 1) for Fermi neurons)") from None
        if 1.0 in values(mu, K):
            raise ValueError(f"IP mean mu must lie in (0, 1) for Fermi neurons, got {mu}")
        if lr_scale is not None:
            lr_scale = per_network("IP lr_scale", list(lr_scale), K, 0.0, math.inf)
        if not (0.0 < a_min < a_max < math.inf) or not (0.0 < b_max < math.inf):
            raise ValueError(
                "IP bounds need 0 < a_min < a_max < inf and 0 < b_max < inf, "
                f"got {a_min}, {a_max}, {b_max}"
            )
        if not hasattr(reservoir, "gain") or not hasattr(reservoir, "last_step"):
            raise ValueError(
                f"IntrinsicPlasticity needs a torchrc Reservoir, got {type(reservoir).__name__}"
            )
        defaults = {"lr": lr, "mu": mu, "a_min": a_min, "a_max": a_max, "b_max": b_max,
                    "lr_scale": lr_scale}  # fmt: skip
        super().__init__([reservoir.gain, reservoir.bias], defaults)
        self.reservoir = reservoir
        self._applied = None  # the StepTrace last applied (refuses to apply one twice)
        self._const_key = self._const = self._hyper = None

    def per_network(self) -> tuple[list[float], list[float]]:
        """Per-network ``(lr_scale_k, mu_k)`` as two lists of K floats (for the fused kernel)."""
        group, K = self.param_groups[0], self.reservoir.gain.shape[0]
        return values(group.get("lr_scale") or 1.0, K), values(group["mu"], K)

    @staticmethod
    def constants(mu: float) -> tuple[float, float, float]:
        """The constants of the update ``Delta b / eta = (y - h)^2 / mu + c``.

        Parameters
        ----------
        mu : float
            Mean of the exponential target, in (0, 1).

        Returns
        -------
        tuple[float, float, float]
            ``(h, c, 1/mu)`` with ``h = mu + 1/2`` and ``c = 1 - h^2 / mu``.
        """
        h = mu + 0.5
        return h, 1.0 - h * h / mu, 1.0 / mu

    def _constants(self, mu, like: torch.Tensor):
        """h, c, 1/mu as Python floats (one mu) or (K, 1, 1) tensors (one mu per network)."""
        key = (mu, like.dtype, like.device)
        if key != self._const_key:
            if isinstance(mu, tuple):
                cols = torch.tensor([self.constants(m) for m in mu], dtype=like.dtype,
                                    device=like.device).T.reshape(3, -1, 1, 1)  # fmt: skip
                self._const = tuple(cols)
            else:
                h, c, inv = self.constants(mu)
                self._const = (h, torch.tensor(c, dtype=like.dtype, device=like.device), inv)
            self._const_key = key
        return self._const

    def _step(self, closure=None):
        """Apply one IP update from the reservoir's last recorded step.

        Parameters
        ----------
        closure : callable, optional
            Called first (e.g. ``lambda: reservoir.step(u)``) to run the network step; its return
            value is returned.

        Returns
        -------
        The closure's return value, or None (IP minimises no output loss).
        """
        loss = None
        if closure is not None:
            with torch.enable_grad():
                loss = closure()
        self.update()
        return loss

    step = run_own_step_hooks(_step)

    def check_finite(self, where: str) -> None:
        """Raise FloatingPointError if gain or bias is non-finite.

        Parameters
        ----------
        where : str
            Which step, for the message.

        Raises
        ------
        FloatingPointError
            NaN or inf in the gains or biases.
        """
        a, b = self.param_groups[0]["params"]
        if not (all_finite(a) and all_finite(b)):
            raise FloatingPointError(
                f"IntrinsicPlasticity {where} made the gains or biases non-finite (lr="
                f"{self.param_groups[0]['lr']:g}; non-finite reservoir activity?)"
            )

    def native_terms(self) -> tuple[float, np.ndarray, tuple[float, float, float]] | None:
        """The terms of one update for a native kernel that applies it itself.

        ``Reservoir.step(u, target=d, learn=(..., ip))`` runs the step and this update in one
        kernel call, then records it with ``count_applied(trace, 1)``.

        Returns
        -------
        tuple[float, numpy.ndarray, tuple[float, float, float]] or None
            ``(lr, hyper (K, 4) float64 [lr scale, h, c, 1/mu], (a_min, a_max, b_max))``, read
            from ``param_groups`` now; None when the update must go through ``step()``: the
            Gaussian rule, step hooks registered, more than one parameter group, parameters
            other than the reservoir's gain and bias, a learning rate that is not a real number.
        """
        groups = self.param_groups
        group = groups[0]
        a, b = group["params"]
        res = self.reservoir
        lr = group["lr"]
        if self.target != "exponential" or len(groups) != 1 or a is not res.gain \
                or b is not res.bias or not isinstance(lr, (float, int)) or has_step_hooks(self):
            return None
        return float(lr), self._hyper_table(group, a.shape[0]), (
            float(group["a_min"]), float(group["a_max"]), float(group["b_max"]))

    def _hyper_table(self, group, K: int) -> np.ndarray:
        """``(K, 4)`` float64 ``[lr scale, h, c, 1/mu]`` of the native kernels (cached)."""
        key = (group["mu"], group.get("lr_scale"), K)
        if self._hyper is None or self._hyper[0] != key:
            scale, mu = self.per_network()
            self._hyper = (key, np.array([[s, *self.constants(m)] for s, m in zip(scale, mu)],
                                         dtype=np.float64))  # fmt: skip
        return self._hyper[1]

    def _native(self, tr, group) -> bool:
        """The update in the native kernel (same rule, ``ip_update_``) when the step ran
        there (``tr.result``) and the reservoir has a plan; False: use PyTorch ops."""
        result = tr.result
        if result is None:
            return False
        res = self.reservoir
        plan = res.fused_plan()
        if plan is None or group["params"][0] is not res.gain or group["params"][1] is not res.bias:
            return False
        bounds = (float(group["a_min"]), float(group["a_max"]), float(group["b_max"]))
        if not plan.ip(result, float(group["lr"]), self._hyper_table(group, plan.K), bounds):
            self.check_finite(f"update {self.state[res.gain]['step']} (reservoir step {tr.index})")
        return True

    def update(self, return_loss: bool = False) -> None:
        """The update itself: what ``step`` runs, minus the closure and Optimizer hooks.

        Parameters
        ----------
        return_loss : bool
            Accepted for symmetry with ``BPDC.update``; IP has no loss, nothing is returned.

        Raises
        ------
        RuntimeError
            No reservoir step yet, or a second update for the same step.
        FloatingPointError
            The update made the gains or biases non-finite.
        """
        tr = self.reservoir.last_step
        if tr is None:
            raise RuntimeError("IntrinsicPlasticity.step() needs a reservoir step first")
        group = self.param_groups[0]
        a, b = group["params"]
        state = self.state[a]
        if tr is self._applied:  # not in self.state: must not survive a state_dict round trip
            raise RuntimeError(
                "IntrinsicPlasticity.step() called twice for the same reservoir step"
            )
        self._applied = tr
        state["step"] = state.get("step", 0) + 1
        if self.target == "exponential" and self._native(tr, group):
            return
        with torch.no_grad():
            self._torch_update(tr, group, a, b, state)

    def _torch_update(self, tr, group, a, b, state) -> None:
        """The rule with PyTorch ops (any device, dtype, batch, target)."""
        x, y = tr.x_res, tr.y_res  # (K, B, M)
        if self.target == "gaussian":
            ip_gaussian_update_(a, b, x, y, group["lr"], group["mu"], group["sigma"],
                                group["a_min"], group["a_max"], group["b_max"])  # fmt: skip
            self.check_finite(f"update {state['step']} (reservoir step {tr.index})")
            return
        h, c, inv_mu = self._constants(group["mu"], y)
        scale = group.get("lr_scale")
        if scale is not None:
            scale = torch.tensor(scale, dtype=a.dtype, device=a.device).unsqueeze(1)
        ip_update_(a, b, x, y, group["lr"], h, c, inv_mu, scale, group["a_min"], group["a_max"],
                   group["b_max"])  # fmt: skip
        self.check_finite(f"update {state['step']} (reservoir step {tr.index})")
