"""The presynaptic second moment of skills to keep (the prior of protected online adaptation).

A reservoir's outputs are linear in its presynaptic vector ``z(k) = [u_enc(k), y(k)]`` (eq. 2),
so how much a change ``ΔW`` of the output rows disturbs an old skill is ``ΔW z`` over the ``z``
the old skill produces. ``skill_moment`` runs the skills' *inputs only* (no joint data)
through the network with the ``predict`` protocol and returns

    mean  (K, P, P) = E[z zᵀ]      over all recorded steps (P = R + N presynaptic units)
    count            = number of recorded steps

which ``torchrc.optim.ReadoutRLS`` (``prior=``) and ``torchrc.optim.OutputProjection``
take. How ``z`` is obtained, through the reservoir's public surface: ``save_state()``; per skill
``reset_state(1, generator=Generator().manual_seed(predict_seed))`` and ``settle_steps`` steps on
the first input (as ``Reservoir.predict_sequence``), then one ``step(u(t))`` per sample,
recording ``last_step.pre`` (the ``z(t)`` that produced the output of sample t); finally
``restore_state()``, so a running state is untouched. The weights are not changed.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import torch

from torchrc.data.inputs import as_inputs

__all__ = ["SkillMoment", "skill_moment"]


class SkillMoment(NamedTuple):
    """``E[z zᵀ]`` (K, P, P) float64 over ``count`` presynaptic vectors (a ``prior=`` pair)."""

    mean: torch.Tensor
    count: int


def _skill_list(skills):
    if isinstance(skills, tuple) and len(skills) == 2 and not isinstance(skills[0], tuple):
        return [skills]            # one (targets, offsets) pair
    out = list(skills)
    if not out:
        raise ValueError("skills must name at least one (targets, offsets) pair")
    for s in out:
        if not (isinstance(s, (tuple, list)) and len(s) == 2):
            raise ValueError("skills must be (targets, offsets) or a sequence of such pairs")
    return out


@torch.no_grad()
def skill_moment(reservoir: torch.nn.Module,
                 skills: tuple | Sequence[tuple]) -> SkillMoment:
    """The second moment of the presynaptic vectors of skills run with the predict protocol.

    Parameters
    ----------
    reservoir : torch.nn.Module
        A ``torchrc.Reservoir`` or a model holding one as ``.reservoir``.
    skills : tuple or sequence of tuple
        One ``(targets (T, 2, 3), offsets (T, 2, 3) or (2, 3))`` pair or a sequence of pairs
        (each is reset and settled separately, as ``model.predict`` runs it).

    Returns
    -------
    SkillMoment
        ``E[z zᵀ]`` (K, P, P) float64 and the number of vectors (module docstring).

    Raises
    ------
    ValueError
        Not a reservoir, or malformed skills.
    """
    net = getattr(reservoir, "reservoir", reservoir)
    if not hasattr(net, "last_step") or not hasattr(net, "save_state"):
        raise ValueError(f"skill_moment needs a torchrc Reservoir, got {type(reservoir).__name__}")
    K, P = net.weight.shape[0], net.weight.shape[-1]
    acc = torch.zeros(K, P, P, dtype=torch.float64, device=net.weight.device)
    count = 0
    saved = net.save_state()
    try:
        for targets, offsets in _skill_list(skills):
            u = as_inputs(targets, offsets, dtype=net.dtype, device=net.device)
            gens = [torch.Generator().manual_seed(net.predict_seed) for _ in range(K)]
            net.reset_state(1, generator=gens)
            for _ in range(net.settle_steps):
                net.step(u[:1])
            zs = []
            for t in range(u.shape[0]):
                net.step(u[t : t + 1])
                zs.append(net.last_step.pre[:, 0].to(torch.float64))    # (K, P)
            z = torch.stack(zs, 1)                                       # (K, T, P)
            acc += z.transpose(1, 2) @ z
            count += u.shape[0]
    finally:
        net.restore_state(saved)
    return SkillMoment(acc / count, count)
