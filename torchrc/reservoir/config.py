"""The knobs of a reservoir (echo-state network or the paper's network) and what they draw.

A ``ReservoirConfig`` holds the reservoir-computing knobs of ``torchrc.Reservoir``::

    spectral_radius   rho(W_rr) after construction (None: the raw uniform draw, Table I)
    leak_rate         a in y(k+1) = (1 - a) y(k) + a f(g x(k+1) + b),   0 < a <= 1
    input_scaling     half-width of the uniform input weights W_in (None: Table I)
    bias              half-width of the uniform initial neuron biases b (IP adapts them)
    activation        f: "tanh", "logistic" (eq. 4) or "identity"
    connectivity      fraction of present reservoir->reservoir connections
    input_connectivity fraction of present input->reservoir connections
    feedback          outputs feed back into the reservoir (feedback_scaling, its half-width)
    readout_bias      a bias b_out on every output
    readout_inputs    the outputs also read the (encoded) input: y_out = W_out [u, y] + b_out
                      (input passthrough; "after" only, zero-initialised connections)
    readout           "after": y_out(k+1) = W_out [u(k), y_out(k), y(k+1)] + b_out (echo-state
                      readout of the new state); "before": y_out(k+1) = W_out [u(k), y_out(k),
                      y(k)] (the paper's eq. 2, the outputs are neurons of the network)
    state_init        what ``reset_state()`` starts from: "zeros" or "random"

``PAPER`` is the paper's network (Table I, logistic units, no leak, output feedback, random
resets); every IK preset passes it explicitly. The echo-state defaults follow the field's usual
choices (tanh, rho = 0.9, 10 % recurrent connectivity, dense input, readout of the new state with
a bias, zero initial state). The per-block tables ``sparseness`` / ``init_range`` of
``torchrc.reservoir.connectivity`` stay the lowest level: a config produces them
(``ReservoirConfig.tables``) and explicit per-block overrides win.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch

from torchrc.errors import ReservoirConfigError
from torchrc.metrics.spectral import spectral_radius
from torchrc.reservoir.connectivity import TABLE_I_INIT_RANGE, TABLE_I_SPARSENESS

__all__ = ["ACTIVATIONS", "PAPER", "ReservoirConfig", "scale_spectral_radius"]

#: Activation names and their code in the native kernel.
ACTIVATIONS = {"logistic": 0, "tanh": 1, "identity": 2}


@dataclass(frozen=True)
class ReservoirConfig:
    """The knobs of a reservoir (see the module docstring); validated on construction."""

    spectral_radius: float | None = 0.9
    leak_rate: float = 1.0
    input_scaling: float | None = 1.0
    bias: float = 0.0
    activation: str = "tanh"
    connectivity: float | None = 0.1
    input_connectivity: float | None = 1.0
    feedback: bool = False
    feedback_scaling: float = 1.0
    readout_bias: bool = True
    readout: str = "after"
    readout_inputs: bool = False
    state_init: str = "zeros"

    def __post_init__(self) -> None:
        sr = self.spectral_radius
        if sr is not None and not (math.isfinite(sr) and sr > 0):
            raise ReservoirConfigError(f"spectral_radius must be finite and > 0, got {sr}")
        if not (0.0 < self.leak_rate <= 1.0):
            raise ReservoirConfigError(f"leak_rate must lie in (0, 1], got {self.leak_rate}")
        for name in ("input_scaling", "feedback_scaling", "bias"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v >= 0):
                raise ReservoirConfigError(f"{name} must be finite and >= 0, got {v}")
        for name in ("connectivity", "input_connectivity"):
            v = getattr(self, name)
            if v is not None and not (0.0 < v <= 1.0):
                raise ReservoirConfigError(f"{name} must lie in (0, 1], got {v}")
        if self.activation not in ACTIVATIONS:
            raise ReservoirConfigError(
                f"activation must be one of {sorted(ACTIVATIONS)}, got {self.activation!r}")
        if self.readout not in ("after", "before"):
            raise ReservoirConfigError(f"readout must be 'after' or 'before', got {self.readout!r}")
        if self.readout_inputs and self.readout != "after":
            raise ReservoirConfigError("readout_inputs needs readout='after' (with 'before' the "
                                       "inputs reach the outputs through Table I's blocks)")
        if self.state_init not in ("zeros", "random"):
            raise ReservoirConfigError(
                f"state_init must be 'zeros' or 'random', got {self.state_init!r}")

    @property
    def paper_form(self) -> bool:
        """Whether the step is the paper's eqs. (2)-(4) exactly (logistic, no leak, outputs read
        the old state, no readout bias): the form the compiled training kernel implements."""
        return (self.activation == "logistic" and self.leak_rate == 1.0
                and self.readout == "before" and not self.readout_bias)

    def as_dict(self) -> dict:
        """The knobs as keyword arguments of ``Reservoir``."""
        return asdict(self)

    def tables(self) -> tuple[dict, dict]:
        """``(sparseness, init_range)`` per block (keys of
        ``torchrc.reservoir.connectivity.CONNECTIONS``) before explicit overrides."""
        sp, ir = dict(TABLE_I_SPARSENESS), dict(TABLE_I_INIT_RANGE)
        if self.connectivity is not None:
            sp["reservoir_reservoir"] = self.connectivity
            ir["reservoir_reservoir"] = 1.0  # rescaled to spectral_radius afterwards
        if self.input_connectivity is not None:
            sp["input_reservoir"] = self.input_connectivity
        if self.input_scaling is not None:
            ir["input_reservoir"] = self.input_scaling
        if self.readout == "after":  # echo-state readout: dense from the reservoir, zero start
            sp["reservoir_output"], ir["reservoir_output"] = 1.0, 0.0
            sp["input_output"] = 1.0 if self.readout_inputs else 0.0
            ir["input_output"] = 0.0
            sp["output_output"] = 0.0
            sp["output_reservoir"] = 1.0 if self.feedback else 0.0
            ir["output_reservoir"] = self.feedback_scaling
        elif not self.feedback:
            sp["output_reservoir"] = 0.0
        return sp, ir


#: The paper's network (Table I): logistic units without leak, raw Table I ranges (no radius
#: scaling), outputs as neurons of the network with feedback, random resets.
PAPER = dict(spectral_radius=None, leak_rate=1.0, input_scaling=None, bias=0.0,
             activation="logistic", connectivity=None, input_connectivity=None, feedback=True,
             readout_bias=False, readout="before", state_init="random")  # fmt: skip


def scale_spectral_radius(w: torch.Tensor, target: float) -> torch.Tensor:
    """``w`` rescaled so that its spectral radius is ``target``.

    Parameters
    ----------
    w : (M, M) tensor
        The recurrent block.
    target : float
        The wanted spectral radius.

    Returns
    -------
    torch.Tensor
        (M, M), ``w * target / rho(w)`` (float64).

    Raises
    ------
    ReservoirConfigError
        The radius of ``w`` is 0 or not finite (e.g. too few connections to form a cycle): no
        scaling reaches ``target`` then.
    """
    rho = float(spectral_radius(w))
    if not (rho > 0 and math.isfinite(rho)):
        raise ReservoirConfigError(
            f"the drawn recurrent matrix has spectral radius {rho}: it cannot be scaled to "
            f"{target} (raise connectivity or n_reservoir)")
    return w * (target / rho)
