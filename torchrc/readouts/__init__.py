"""Readouts of a reservoir: linear maps from states to outputs, fitted offline or online.

    states = net.run(u)                                        # (T, M)
    readout = torchrc.readouts.Ridge(alpha=1e-6).fit(states, y, washout=100)
    y_hat = readout(states)                                    # (T, O)
    net.set_readout(readout)                                   # then net.generate(...)

One interface (``Readout``): ``fit(states, targets, washout=)``
offline, ``partial_fit(states, targets)`` online (one or more rows at a time), ``forward``.
Files: ``base`` (the interface, shape checks), ``ridge`` (closed form, accumulating),
``rls`` (recursive least squares with a forgetting factor), ``lms`` (LMS and BPDC's normalised
rule on states).
"""

from torchrc.readouts.base import Readout
from torchrc.readouts.lms import BPDC, LMS
from torchrc.readouts.ridge import Ridge
from torchrc.readouts.rls import RLS

__all__ = ["BPDC", "LMS", "RLS", "Readout", "Ridge"]
