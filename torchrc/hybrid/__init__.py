"""The learned guess refined by feedback, and online feedback-error learning (paper section V.A).

    hybrid = torchrc.HybridIK(model, robot, steps=3, tol=1e-4)    # HybridIK(None, robot): no model
    q = hybrid.solve(targets (2, 3), offsets (2, 3))               # (n,)
    q = hybrid.track(targets (T, 2, 3), offsets, adapt=False)      # (T, n); adapt=True learns online
    learner = ReservoirAdapter(model, readout="rls", protect=[(P, o) for o in old_offsets])
    q = hybrid.track(targets, offsets, adapt=True, learner=learner)  # learns, keeps the old skill
"""

from torchrc.hybrid.adapt import GradientAdapter, ReservoirAdapter, adapter_for
from torchrc.hybrid.protect import SkillMoment, skill_moment
from torchrc.hybrid.solver import HybridIK, RefineResult

__all__ = ["GradientAdapter", "HybridIK", "RefineResult", "ReservoirAdapter", "SkillMoment",
           "adapter_for", "skill_moment"]
