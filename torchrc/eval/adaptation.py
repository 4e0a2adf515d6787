"""Feedback-error learning measured: the demonstration cases, one run, its figure.

Two cases the network was never trained on (``CASES``, both reachable by the controller):
``tool20x`` — the training pattern with the right tool 20 cm along x (offset (0.20, 0, 0)) — and
``circle20`` — right-hand circles of r = 20 cm (default offset). ``adaptation_run`` runs
``revs`` revolutions (256 samples each) of ``HybridIK(model, robot, steps=3).track(...,
adapt=True, learner=learner)`` and reports, in metres:

* ``per_rev`` — the feed-forward error (eq. 6, before refinement) averaged per revolution;
* ``predict_before`` / ``predict_after`` — the model's test protocol on the case (reset, settle,
  one step per sample);
* ``train_before`` / ``train_after`` — ``predict`` on the training pattern with the four training
  offsets (forgetting), and ``worst_change`` (the largest relative change, + = worse);
* ``refined_max`` — the largest residual after refinement.

Used by ``scripts/hybrid_adaptation.py`` (all options) and by the report
(``torchrc.paper.hybrid``).
"""

from __future__ import annotations

import os
import time
from typing import TYPE_CHECKING, Any

import torch

from torchrc.data import LEFT_CENTER, RIGHT_CENTER, TRAIN_OFFSETS, circle, training_pattern
from torchrc.hybrid import HybridIK
from torchrc.robot.metrics import tool_tip_error

if TYPE_CHECKING:
    from torchrc.hybrid.adapt import GradientAdapter, ReservoirAdapter
    from torchrc.models.protocol import IKModel
    from torchrc.robot.control import WholeBodyController
    from torchrc.robot.kinematics import ToolKinematics

__all__ = ["CASES", "adaptation_run", "cases", "old_skills", "plot_adaptation"]

CASES = ("tool20x", "circle20")


def cases() -> dict:
    """The inputs of the cases.

    Returns
    -------
    dict of str to (Tensor, Tensor)
        name (``CASES``) -> (targets (256, 2, 3), offsets (2, 3)) (m).
    """
    return {"tool20x": (training_pattern(), torch.tensor([[0.05, 0.0, 0.0], [0.20, 0.0, 0.0]])),
            "circle20": (circle(0.2, RIGHT_CENTER, 256, left=LEFT_CENTER),
                         TRAIN_OFFSETS["default"])}


def old_skills() -> list:
    """The trained skill, inputs only (what ``ReservoirAdapter(protect=...)`` keeps).

    Returns
    -------
    list of (Tensor, Tensor)
        The training pattern (256, 2, 3) with each training offset (2, 3).
    """
    P = training_pattern()
    return [(P, TRAIN_OFFSETS[k]) for k in TRAIN_OFFSETS]


def _err(robot, model, x, o) -> float:
    return tool_tip_error(robot, model.predict(x, o), x, o)


def adaptation_run(model: IKModel, robot: ToolKinematics, case: str,
                   learner: ReservoirAdapter | GradientAdapter, *, revs: int = 20,
                   controller: WholeBodyController | None = None, writer: Any = None) -> dict:
    """``revs`` revolutions of adaptive tracking of ``case``.

    Parameters
    ----------
    model : IKModel
        The trained model (changed in place by ``learner``).
    robot : ToolKinematics
        Its robot.
    case : str
        One of ``CASES``.
    learner : ReservoirAdapter or GradientAdapter
        An adapter of ``model``.
    revs : int, default 20
        Revolutions of 256 samples.
    controller : WholeBodyController, optional
        The refining controller (default ``HybridIK``'s).
    writer : torch.utils.tensorboard.SummaryWriter, optional
        Logs ``adapt/feed_forward_error`` per sample and ``adapt/feed_forward_error_per_rev``.

    Returns
    -------
    dict
        The quantities of the module docstring (m), ``case``, ``first_rev_below_1cm`` and
        ``wall_s``.

    Raises
    ------
    ValueError
        An unknown case or ``revs`` < 1.
    """
    if case not in CASES:
        raise ValueError(f"case must be one of {CASES}, got {case!r}")
    if not (isinstance(revs, int) and revs >= 1):
        raise ValueError(f"revs must be an int >= 1, got {revs!r}")
    x, o = cases()[case]
    P = training_pattern()
    hy = HybridIK(model, robot, steps=3, controller=controller)
    before = _err(robot, model, x, o)
    train_before = [_err(robot, model, P, TRAIN_OFFSETS[k]) for k in TRAIN_OFFSETS]
    per_rev, res_max = [], 0.0
    t0 = time.perf_counter()
    for _ in range(revs):
        n0 = len(learner.history)
        hy.track(x, o, adapt=True, learner=learner)
        res_max = max(res_max, float(hy.last_residual.max()))
        h = learner.history[n0:]
        per_rev.append(sum(h) / len(h))
        if writer is not None:
            for i, e in enumerate(h):
                writer.add_scalar("adapt/feed_forward_error", e, n0 + i)
            writer.add_scalar("adapt/feed_forward_error_per_rev", per_rev[-1], len(per_rev))
    wall = time.perf_counter() - t0
    after = _err(robot, model, x, o)
    train_after = [_err(robot, model, P, TRAIN_OFFSETS[k]) for k in TRAIN_OFFSETS]
    return {"case": case, "per_rev": per_rev, "predict_before": before, "predict_after": after,
            "train_before": train_before, "train_after": train_after,
            "worst_change": max(b / a - 1 for a, b in zip(train_before, train_after)),
            "first_rev_below_1cm": next((i + 1 for i, e in enumerate(per_rev) if e < 0.01), None),
            "refined_max": res_max, "wall_s": wall}


def plot_adaptation(curves: dict, path: str | os.PathLike, title: str = "") -> None:
    """Draw the per-revolution feed-forward error, one panel per case, to a PNG.

    Parameters
    ----------
    curves : dict of (str, str) to list of float
        (model name, case) -> the per-revolution feed-forward error (m).
    path : str or os.PathLike
        The PNG to write.
    title : str, optional
        Added to each panel's title.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, len(CASES), figsize=(10, 3.6), sharey=True)
    for i, case in enumerate(CASES):
        for (name, c), v in curves.items():
            if c == case:
                ax[i].semilogy(range(1, len(v) + 1), [100 * e for e in v], "-o", ms=3, label=name)
        ax[i].axhline(1.0, color="gray", lw=0.8, ls=":")
        ax[i].set_title(f"{case}" + (f" ({title})" if title else ""))
        ax[i].set_xlabel("revolution (256 samples)")
        ax[i].grid(alpha=0.3)
    ax[0].set_ylabel("feed-forward error, eq. (6) [cm]")
    ax[-1].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)
