"""The learned guess refined by feedback, and online feedback-error learning (paper section V.A).

    hybrid = torchrc.HybridIK(model, robot, steps=3, tol=1e-4)    # HybridIK(None, robot): no model
    q = hybrid.solve(targets (2, 3), offsets (2, 3))               # (n,)
    q = hybrid.track(targets (T, 2, 3), offsets, adapt=False)      # (T, n); adapt=True learns online
"""

from torchrc.hybrid.adapt import GradientAdapter, ReservoirAdapter, adapter_for
from torchrc.hybrid.solver import HybridIK, RefineResult

__all__ = ["GradientAdapter", "HybridIK", "RefineResult", "ReservoirAdapter", "adapter_for"]
