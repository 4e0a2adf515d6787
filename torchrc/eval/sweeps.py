"""Generalization sweeps of the paper (section IV.B–C, Fig. 5, 6, 7, Table II) for any model.

A sweep is a list of ``Case``s (a target trajectory with one offset); ``evaluate`` runs any model
that implements ``predict(targets, offsets)`` on them and returns tidy rows; ``reference`` runs the
analytic controller on the same cases, so every curve has its floor.

Sweeps (names are the ``sweep`` column of the rows):

* ``spatial`` (Fig. 5): the right tool tip on circles of radius 2, 4, …, 20 cm around the training
  centre, the left tool tip fixed at its circle centre; for each of the four training offsets.
* ``tool`` (Fig. 7): the 10 cm training circle; right offset ``default + length·Δ/|Δ|`` for
  Δ ∈ {x, y, z, xyz}, length 0…15 cm in 1 cm steps (``offset`` column = direction name).
* ``train``: the training pattern with each training offset (the training error, measured with
  the same protocol as every test).
* ``heldout-shape``, ``heldout-offset``: validation never trained or tuned on (ellipse,
  figure-eight and square motions with the training offsets; the training circle with offsets
  along new directions), see ``heldout_cases``.
* ``test-circle``, ``test-line``, ``test-static`` (Table II, Fig. 6): the three test offsets on the
  training circle, on a straight right-to-left line (Fig. 6b) and on one static target (Fig. 6a).

Each row: ``model, sweep, parameter, offset, seed, error, error_unclamped, max_error`` — errors in
metres by eq. (6) (joint angles clamped to the limits before FK; ``error_unclamped`` without).
Test trajectories keep the training pattern's sample spacing: ``SAMPLES_PER_REV`` samples per
revolution, close to the training circles' 85 (right hand) and 128 (left hand).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import torch

from torchrc.data import (
    LEFT_CENTER,
    LINE_END,
    LINE_START,
    RIGHT_CENTER,
    STATIC_TARGET,
    TRAIN_OFFSETS,
    TRAIN_RADIUS,
    Placement,
    circle,
    line,
    static,
    sweep_offset,
)
from torchrc.models.protocol import IKModel, raw_predict
from torchrc.robot.control import WholeBodyController
from torchrc.robot.kinematics import ToolKinematics
from torchrc.robot.metrics import tool_tip_distances, tool_tip_error
from torchrc.types import TensorLike

__all__ = ["Case", "SPATIAL_RADII", "TOOL_LENGTHS", "TOOL_DIRECTIONS", "SAMPLES_PER_REV",
           "LINE_START", "LINE_END", "STATIC_TARGET", "spatial_cases", "tool_cases",
           "test_cases", "train_cases", "heldout_cases", "all_cases", "HELDOUT_DIRECTIONS", "evaluate", "reference"]

SPATIAL_RADII = tuple(round(0.02 * k, 2) for k in range(1, 11))   # 2 … 20 cm
TOOL_LENGTHS = tuple(round(0.01 * k, 2) for k in range(0, 16))    # 0 … 15 cm
TOOL_DIRECTIONS = ("x", "y", "z", "xyz")
SAMPLES_PER_REV = 100
LINE_SAMPLES = 50   # Fig. 2b / 6b line (torchrc.data.LINE_START -> LINE_END)
STATIC_SAMPLES = 10  # Fig. 2a / 6a target (torchrc.data.STATIC_TARGET), held


@dataclass(frozen=True)
class Case:
    """One test trajectory.

    Parameters
    ----------
    sweep : str
        The sweep it belongs to (``"spatial"``, ``"tool"``, ``"test-circle"``, ...).
    parameter : float
        The swept parameter in the paper's units (m): a radius, a tool length, or 0.
    offset : str
        The offset's name (or ``"<what>/<offset>"``).
    targets : Tensor, shape (T, 2, 3)
        Left and right targets (m).
    offsets : Tensor, shape (2, 3)
        Left and right tool offsets (m).
    """

    sweep: str
    parameter: float
    offset: str
    targets: torch.Tensor
    offsets: torch.Tensor

    @property
    def key(self) -> tuple:
        """``(sweep, parameter, offset)``: what identifies the case among a sweep's rows."""
        return (self.sweep, self.parameter, self.offset)


def _check_values(name, values, low=0.0):
    vals = tuple(float(v) for v in values)
    if not vals:
        raise ValueError(f"{name} must not be empty")
    for v in vals:
        if not math.isfinite(v) or v < low:
            raise ValueError(f"{name} must be finite and >= {low}, got {v}")
    return vals


def spatial_cases(radii: Iterable[float] = SPATIAL_RADII,
                  offsets: Mapping[str, TensorLike] | None = None,
                  samples_per_rev: int = SAMPLES_PER_REV, ws: Placement | None = None) -> list[Case]:
    """Fig. 5: a right circle of each radius around the right centre, the left hand fixed.

    Parameters
    ----------
    radii : iterable of float, default SPATIAL_RADII
        Radii in the paper's units (m, > 0); they are the ``parameter`` column.
    offsets : mapping of str to TensorLike (2, 3), optional
        Default the (placed) training offsets.
    samples_per_rev : int, default SAMPLES_PER_REV
        Samples per circle.
    ws : Placement, optional
        A robot's placement (``torchrc.data.placement``; radii are scaled to the robot).
        Default the paper's.

    Returns
    -------
    list of Case
        One per (offset, radius).

    Raises
    ------
    ValueError
        Empty, non-finite or non-positive radii.
    """
    radii = _check_values("radii", radii)
    if any(r == 0 for r in radii):
        raise ValueError("radii must be > 0")
    if ws is not None and not ws.is_paper:
        offsets = ws.train_offsets if offsets is None else offsets
        return [Case("spatial", r, name, circle(ws.length(r), ws.right_center, samples_per_rev,
                                                left=ws.left_center), o)
                for name, o in offsets.items() for r in radii]
    offsets = TRAIN_OFFSETS if offsets is None else offsets
    return [Case("spatial", r, name, circle(r, RIGHT_CENTER, samples_per_rev, left=LEFT_CENTER), o)
            for name, o in offsets.items() for r in radii]


def tool_cases(lengths: Iterable[float] = TOOL_LENGTHS, directions: Iterable[str] = TOOL_DIRECTIONS,
               radius: float = TRAIN_RADIUS, samples_per_rev: int = SAMPLES_PER_REV,
               ws: Placement | None = None) -> list[Case]:
    """Fig. 7: the training-radius circle with right offset ``default + length·Δ/|Δ|``.

    Parameters
    ----------
    lengths : iterable of float, default TOOL_LENGTHS
        Tool lengths in the paper's units (m, >= 0).
    directions : iterable of str, default TOOL_DIRECTIONS
        Direction names Δ (``torchrc.data.sweep_offset``).
    radius : float, default TRAIN_RADIUS
        The circle's radius in the paper's units (m).
    samples_per_rev : int, default SAMPLES_PER_REV
        Samples per circle.
    ws : Placement, optional
        A robot's placement (default the paper's).

    Returns
    -------
    list of Case
        One per (direction, length).

    Raises
    ------
    ValueError
        Empty, non-finite or negative lengths.
    """
    lengths = _check_values("lengths", lengths)
    if ws is not None and not ws.is_paper:
        targets = circle(ws.length(radius), ws.right_center, samples_per_rev, left=ws.left_center)
        return [Case("tool", L, d, targets, ws.sweep_offset(d, L))
                for d in directions for L in lengths]
    targets = circle(radius, RIGHT_CENTER, samples_per_rev, left=LEFT_CENTER)
    return [Case("tool", L, d, targets, sweep_offset(d, L)) for d in directions for L in lengths]


def test_cases(offsets: Mapping[str, TensorLike] | None = None,
               samples_per_rev: int = SAMPLES_PER_REV, ws: Placement | None = None) -> list[Case]:
    """Table II test offsets on the training circle, the Fig. 6b line and the Fig. 6a target.

    Parameters
    ----------
    offsets : mapping of str to TensorLike (2, 3), optional
        Default the (placed) Table II test offsets.
    samples_per_rev : int, default SAMPLES_PER_REV
        Samples of the circle.
    ws : Placement, optional
        A robot's placement (default the paper's).

    Returns
    -------
    list of Case
        Three per offset (``test-circle``, ``test-line``, ``test-static``).
    """
    ws = ws or Placement()
    offsets = ws.test_offsets if offsets is None else offsets
    circ = circle(ws.train_radius, ws.right_center, samples_per_rev, left=ws.left_center)
    lin = line(ws.line_start, ws.line_end, LINE_SAMPLES, left=ws.left_center)
    stat = static(torch.tensor(ws.static_target, dtype=torch.float64), STATIC_SAMPLES)
    cases = []
    for name, o in offsets.items():
        cases += [Case("test-circle", 0.0, name, circ, o), Case("test-line", 0.0, name, lin, o),
                  Case("test-static", 0.0, name, stat, o)]
    return cases


def train_cases(offsets: Mapping[str, TensorLike] | None = None,
                ws: Placement | None = None) -> list[Case]:
    """The training pattern (Fig. 4) with each training offset.

    This is the training error, measured with the test protocol (reset, settle, free run).

    Parameters
    ----------
    offsets : mapping of str to TensorLike (2, 3), optional
        Default the (placed) training offsets.
    ws : Placement, optional
        A robot's placement (default the paper's).

    Returns
    -------
    list of Case
        One per offset.
    """
    ws = ws or Placement()
    offsets = ws.train_offsets if offsets is None else offsets
    pattern = ws.training_pattern()
    return [Case("train", 0.0, name, pattern, o) for name, o in offsets.items()]


#: Held-out offset directions (never trained, tuned on, or part of the paper's sweeps).
HELDOUT_DIRECTIONS = {"x-y": (1.0, -1.0, 0.0), "y+z": (0.0, 1.0, 1.0), "-y": (0.0, -1.0, 0.0),
                      "-z": (0.0, 0.0, -1.0)}


def _shape(kind: str, n: int, ws: Placement | None = None) -> torch.Tensor:
    """Held-out right-hand motions around RIGHT_CENTER (left fixed at LEFT_CENTER) -> (n, 2, 3)."""
    ws = ws or Placement()
    th = torch.arange(n, dtype=torch.float64) / n * 2 * math.pi
    c = torch.tensor(ws.right_center, dtype=torch.float64)
    if kind == "ellipse":      # 16 x 8 cm, tilted 30 degrees
        a, b, phi = 0.16, 0.08, math.pi / 6
        y, z = a * torch.cos(th), b * torch.sin(th)
        y, z = y * math.cos(phi) - z * math.sin(phi), y * math.sin(phi) + z * math.cos(phi)
    elif kind == "eight":      # figure-eight (Lissajous 1:2), 15 x 8 cm
        y, z = 0.15 * torch.sin(th), 0.08 * torch.sin(2 * th)
    elif kind == "square":     # a 20 cm square, corners included (non-smooth)
        s = (th / (2 * math.pi) * 4)
        k, f = s.floor(), s - s.floor()
        corners = torch.tensor([[0.1, 0.1], [-0.1, 0.1], [-0.1, -0.1], [0.1, -0.1], [0.1, 0.1]],
                               dtype=torch.float64)
        p = corners[k.long()] + f[:, None] * (corners[k.long() + 1] - corners[k.long()])
        y, z = p[:, 0], p[:, 1]
    else:
        raise KeyError(f"unknown held-out shape '{kind}'")
    if not ws.is_paper:
        y, z = y * ws.scale, z * ws.scale
    right = torch.stack([c[0].expand(n), c[1] + y, c[2] + z], dim=-1)
    left = torch.tensor(ws.left_center, dtype=torch.float64).expand(n, 3)
    return torch.stack([left, right], dim=1)


def heldout_cases(samples_per_rev: int = SAMPLES_PER_REV, ws: Placement | None = None) -> list[Case]:
    """Validation cases never used for training or tuning.

    New shapes (ellipse, figure-eight, square) with the training offsets (``offset`` =
    ``"<shape>/<offset>"``), and the training circle with offsets along new directions
    (``HELDOUT_DIRECTIONS``, 5 and 10 cm from the default).

    Parameters
    ----------
    samples_per_rev : int, default SAMPLES_PER_REV
        Samples per shape.
    ws : Placement, optional
        A robot's placement (default the paper's).

    Returns
    -------
    list of Case
        ``heldout-shape`` and ``heldout-offset`` cases.
    """
    ws = ws or Placement()
    cases = []
    for kind in ("ellipse", "eight", "square"):
        t = _shape(kind, samples_per_rev, ws)
        for name, o in ws.train_offsets.items():
            cases.append(Case("heldout-shape", 0.0, f"{kind}/{name}", t, o))
    circ = circle(ws.train_radius, ws.right_center, samples_per_rev, left=ws.left_center)
    for dname, delta in HELDOUT_DIRECTIONS.items():
        for L in (0.05, 0.10):
            cases.append(Case("heldout-offset", L, dname, circ, ws.sweep_offset(delta, L)))
    return cases


def all_cases(radii: Iterable[float] = SPATIAL_RADII, lengths: Iterable[float] = TOOL_LENGTHS,
              ws: Placement | None = None) -> list[Case]:
    """Every sweep of the paper, the training pattern and the held-out cases.

    Parameters
    ----------
    radii : iterable of float, default SPATIAL_RADII
        The spatial sweep's radii (``spatial_cases``).
    lengths : iterable of float, default TOOL_LENGTHS
        The tool sweep's lengths (``tool_cases``).
    ws : Placement, optional
        A robot's placement (``torchrc.data.placement(robot)``; default the paper's).

    Returns
    -------
    list of Case
        Train, spatial, tool, test and held-out cases, in that order.
    """
    return (train_cases(ws=ws) + spatial_cases(radii, ws=ws) + tool_cases(lengths, ws=ws)
            + test_cases(ws=ws) + heldout_cases(ws=ws))


def _row(model: str, seed, case: Case, robot: ToolKinematics, q: torch.Tensor) -> dict:
    dist = tool_tip_distances(robot, q, case.targets, case.offsets, clamp=True)
    return {
        "model": model, "sweep": case.sweep, "parameter": case.parameter, "offset": case.offset,
        "seed": seed, "error": float(dist.mean()),
        "error_unclamped": tool_tip_error(robot, q, case.targets, case.offsets, clamp=False),
        "max_error": float(dist.max()),
    }


def evaluate(model: IKModel, robot: ToolKinematics, cases: list[Case], name: str,
             seed: int | None = None, progress: Any = None) -> list[dict]:
    """Run ``model.predict`` (raw: ``clamp=False`` where offered) on every case.

    Parameters
    ----------
    model : IKModel
        The model.
    robot : ToolKinematics
        Its robot.
    cases : list of Case
        The cases.
    name : str
        The rows' ``model``.
    seed : int, optional
        The rows' ``seed``.
    progress : tqdm-like, optional
        ``progress.update(1)`` after each case.

    Returns
    -------
    list of dict
        One row per case (module docstring; ``error`` clamps, ``error_unclamped`` does not).

    Raises
    ------
    ValueError
        ``predict`` returned the wrong shape or NaN/inf.
    """
    rows = []
    with torch.no_grad():
        for case in cases:
            q = torch.as_tensor(raw_predict(model, case.targets, case.offsets)).to(robot.dtype)
            if q.shape != (case.targets.shape[0], robot.dof):
                raise ValueError(f"{name}.predict returned shape {tuple(q.shape)}, expected "
                                 f"({case.targets.shape[0]}, {robot.dof})")
            if not torch.isfinite(q).all():
                raise ValueError(f"{name}.predict returned NaN/inf on {case.key}")
            rows.append(_row(name, seed, case, robot, q))
            if progress is not None:
                progress.update(1)
    return rows


def reference(cases: list[Case], robot: ToolKinematics | None = None,
              controller: WholeBodyController | None = None, cache: bool = True) -> tuple:
    """The analytic controller on the same cases (the floor of every curve).

    Cases of equal length are batched into one ``torchrc.data.ground_truth`` call, which starts
    from the posture that ``solve`` finds for the first sample (so the initial approach is not
    counted).

    Parameters
    ----------
    cases : list of Case
        The cases.
    robot : ToolKinematics, optional
        Default the controller's robot, else ASIMO.
    controller : WholeBodyController, optional
        Default ``WholeBodyController(robot)``.
    cache : bool, default True
        Cache the ground truth on disk.

    Returns
    -------
    rows : list of dict
        Rows of model ``"controller"`` (seed ``None``).
    postures : dict
        ``case.key -> q (T, n)``.
    """
    from torchrc.data import ground_truth

    if robot is None:
        robot = controller.robot if controller is not None else None
    if robot is None:
        from torchrc.robot.load import load_robot
        robot = load_robot("asimo")
    rows, postures = [], {}
    groups: dict[int, list[Case]] = {}
    for c in cases:
        groups.setdefault(c.targets.shape[0], []).append(c)
    with torch.no_grad():
        for group in groups.values():
            tg = torch.stack([c.targets for c in group]).to(robot.dtype)
            of = torch.stack([c.offsets for c in group]).to(robot.dtype)
            q = ground_truth(tg, of, robot, controller, settle="solve", cache=cache)
            for c, qc in zip(group, q):
                rows.append(_row("controller", None, c, robot, qc))
                postures[c.key] = qc
    return rows, postures
