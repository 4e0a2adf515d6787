"""Intrinsic plasticity (IP) for Fermi reservoir neurons, exponential target distribution.

J. Triesch, "A gradient rule for the plasticity of a neuron's intrinsic excitability", ICANN 2005
(and NIPS 17); J. J. Steil, "Online reservoir adaptation by intrinsic plasticity for
backpropagation-decorrelation and echo state learning", Neural Networks 20(3), 2007. The paper
(section III, Table I) uses eta 0.025 -> 0.0001 and mean mu = 0.1.
"""

from __future__ import annotations

import math

import torch
from torch.optim import Optimizer

__all__ = ["IntrinsicPlasticity"]


class IntrinsicPlasticity(Optimizer):
    r"""IP on the gain ``a`` and bias ``b`` of the reservoir neurons, eq. (4).

    For every reservoir neuron with activity :math:`y = f(x) = 1/(1 + \exp(-a x - b))`, where
    :math:`x` is the net input *before* gain and bias (eq. 2), one stochastic-gradient step towards
    an exponential output distribution of mean :math:`\mu` (minimum KL divergence, Triesch 2005):

    .. math::

        \Delta b &= \eta \left(1 - \left(2 + \tfrac{1}{\mu}\right) y + \tfrac{y^2}{\mu}\right) \\
        \Delta a &= \tfrac{\eta}{a} + x\, \Delta b

    with :math:`x = x(k+1)`, :math:`y = y(k+1)` of the reservoir's last step and the old :math:`a`;
    then :math:`a \leftarrow a + \Delta a`, :math:`b \leftarrow b + \Delta b`. Output neurons are
    linear and not adapted. With a state batch ``B > 1`` the mean over the batch is applied;
    stacked networks are updated independently.

    Numerical guard: after each update ``a`` is clamped to ``[a_min, a_max]`` (positive, finite;
    the :math:`\eta/a` term pushes small gains up, the clamp catches a large negative
    :math:`x \Delta b`) and ``b`` to ``[-b_max, b_max]``.

    Parameters
    ----------
    reservoir : Reservoir
        Its ``gain`` and ``bias`` ``(K, M)`` are the parameters of this optimizer.
    lr : float
        :math:`\eta` (Table I: 0.025 at the start, decayed to 0.0001).
    mu : float
        Mean of the target exponential distribution (Table I: 0.1), in (0, 1).
    a_min, a_max, b_max : float
        Clamp bounds (defaults 1e-3, 1e3, 1e3).
    """

    def __init__(
        self,
        reservoir,
        lr: float = 0.025,
        mu: float = 0.1,
        a_min: float = 1e-3,
        a_max: float = 1e3,
        b_max: float = 1e3,
    ) -> None:
        if not lr >= 0.0:
            raise ValueError(f"IP learning rate must be >= 0, got {lr}")
        if not 0.0 < mu < 1.0:
            raise ValueError(f"IP mean mu must lie in (0, 1) for Fermi neurons, got {mu}")
        if not (0.0 < a_min < a_max < math.inf) or not (0.0 < b_max < math.inf):
            raise ValueError(
                "IP bounds need 0 < a_min < a_max < inf and 0 < b_max < inf, "
                f"got {a_min}, {a_max}, {b_max}"
            )
        if not hasattr(reservoir, "gain") or not hasattr(reservoir, "last_step"):
            raise ValueError(
                f"IntrinsicPlasticity needs a torchrc Reservoir, got {type(reservoir).__name__}"
            )
        defaults = {"lr": lr, "mu": mu, "a_min": a_min, "a_max": a_max, "b_max": b_max}
        super().__init__([reservoir.gain, reservoir.bias], defaults)
        self.reservoir = reservoir
        self._applied = None  # the StepTrace last applied (refuses to apply one twice)
        self._const_key = self._const = None

    def _constants(self, mu: float, like: torch.Tensor):
        key = (mu, like.dtype, like.device)
        if key != self._const_key:
            h = mu + 0.5
            self._const = (h, torch.tensor(1.0 - h * h / mu, dtype=like.dtype, device=like.device))
            self._const_key = key
        return self._const

    @torch.no_grad()
    def step(self, closure=None):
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
        self._update()
        return loss

    def _update(self, return_loss: bool = False) -> None:
        """The update itself (what :meth:`step` runs, minus closure and Optimizer hooks)."""
        tr = self.reservoir._st.trace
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

        eta, mu = group["lr"], group["mu"]
        x, y = tr.x_res, tr.y_res  # (K, B, M)
        # Delta b / eta = 1 - (2 + 1/mu) y + y^2/mu = (y - h)^2 / mu + c,
        # with h = mu + 1/2 and c = 1 - h^2/mu (two tensor ops instead of four)
        h, c = self._constants(mu, y)
        t = torch.sub(y, h)
        q = torch.addcmul(c, t, t, value=1.0 / mu)
        qa = torch.addcmul(
            a.reciprocal().unsqueeze(1), x, q
        )  # Delta a / eta = 1/a + x Delta b / eta
        if q.shape[1] == 1:
            q, qa = q.squeeze(1), qa.squeeze(1)
        else:
            q, qa = q.mean(1), qa.mean(1)
        a.add_(qa, alpha=eta).clamp_(group["a_min"], group["a_max"])
        b.add_(q, alpha=eta).clamp_(-group["b_max"], group["b_max"])
