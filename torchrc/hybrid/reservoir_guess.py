"""A native guess for one query from the paper's reservoir model: settle + query in one call.

``torchrc.models.ReservoirIK`` answers a query the way ``predict`` does (``predict_sequence``
of the reservoir): reset to the fixed start of ``predict_seed``, ``settle_steps`` steps on the
input, then one step whose outputs are the joint angles::

    u  = [d_left, d_right, x_left, x_right]          (12,)  offsets, then targets (as_inputs)
    q  = x_O after settle_steps + 1 steps on u        (n,)

``ReservoirGuess`` runs that through the reservoir's public native entry
``Reservoir.settle_query`` (one kernel call, no torch op, the running state untouched), on
the model's live weights (an online adaptation is seen at once). Equal to the torch route
``model.predict_u`` to float rounding (``tests/test_reservoir_guess.py``). ``HybridIK`` uses it
through ``torchrc.hybrid.guess.native_guess`` in ``solve`` and ``step(adapt=False)``; its
``track``/``predict`` keep the torch route.

The guess is a cold start (``cold = True``): ``HybridIK.step`` keeps stepping the network
from its running state instead (one network step per control cycle), so a stream is unchanged.

``settle_steps`` may be set lower than the model's for the guess only (fewer network steps, a
rougher guess, more refinement); the default is the model's own.
"""

from __future__ import annotations

import numpy as np
import torch

__all__ = ["ReservoirGuess"]


class ReservoirGuess:
    """The native settle + query of a reservoir model (see the module docstring).

    Parameters
    ----------
    model : torch.nn.Module
        A ``torchrc.models.ReservoirIK`` (its ``reservoir`` answers).
    settle_steps : int, optional
        Settling steps of the guess (default: the reservoir's ``settle_steps``, the
        protocol of ``predict``).

    Raises
    ------
    ValueError
        A negative ``settle_steps``.
    """

    #: a cold start (reset + settle) per query: not the state-keeping step of a stream
    cold = True

    def __init__(self, model: torch.nn.Module, settle_steps: int | None = None) -> None:
        if settle_steps is not None and (isinstance(settle_steps, bool) or
                                         not isinstance(settle_steps, int) or settle_steps < 0):
            raise ValueError(f"settle_steps must be an int >= 0, got {settle_steps!r}")
        self.model = model
        self.settle_steps = settle_steps
        self._u = np.empty(12)

    def __call__(self, x: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Targets x (2, 3), offsets d (2, 3) float64 -> the guess q (n,) float64.

        Parameters
        ----------
        x : numpy.ndarray
            ``(2, 3)`` tool-tip targets [left, right] (m).
        d : numpy.ndarray
            ``(2, 3)`` tool offsets (m).

        Returns
        -------
        numpy.ndarray
            ``(n,)`` float64, the model's joint angles (not clamped).

        Raises
        ------
        ValueError
            x or d holds NaN or inf.
        FloatingPointError
            The network's answer is not finite.
        """
        u = self._u
        u[:6] = d.reshape(6)
        u[6:] = x.reshape(6)
        res = self.model.reservoir
        try:
            q = res.settle_query(u, self.settle_steps)
        except ValueError:
            for name, a in (("targets", x), ("offsets", d)):
                if not np.isfinite(a).all():
                    raise ValueError(f"{name} contains NaN or inf") from None
            raise
        if q is None:  # no native route now (e.g. a weight requiring grad): the torch route
            with torch.no_grad():
                q = res.predict_sequence(torch.from_numpy(u[None].copy()).to(res.dtype))[0]
            q = q.numpy()
        return np.array(q, dtype=np.float64)
