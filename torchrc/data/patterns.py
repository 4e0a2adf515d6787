"""Target trajectories of the paper: the training pattern (Fig. 4) and the test motions.

All trajectories are ``(T, 2, 3)`` float64 tensors of tool-tip targets [left, right] in metres,
world frame (x forward, y left, z up, origin on the ground), sampled at the controller's 5 Hz.
The workspace is the vertical plane ``x = PLANE_X`` in front of the robot: circles around
``LEFT_CENTER`` / ``RIGHT_CENTER`` (0.75 m above ground, ±0.25 m from the body axis).

``PLANE_X = 0.30`` m: the paper does not give the plane's distance; 0.30 m in front of the
shoulders keeps the 20 cm circles of Fig. 5 with a 15 cm tool (the x-test offset) reachable with
the 0.43 m arm and the hip (the far points need the hip to lean and lower) while the near points
still leave the elbow room to bend.
"""

from __future__ import annotations

import math

import torch

from torchrc.types import TensorLike

__all__ = [
    "CENTER_Y",
    "CENTER_Z",
    "LEFT_CENTER",
    "PLANE_X",
    "RIGHT_CENTER",
    "TRAIN_LENGTH",
    "TRAIN_RADIUS",
    "TRAIN_REVOLUTIONS",
    "circle",
    "circle_points",
    "line",
    "static",
    "training_pattern",
]

#: Distance of the vertical target plane in front of the robot (m).
PLANE_X = 0.30
#: Height of the circle centres over ground (m) and their distance from the body axis.
CENTER_Z = 0.75
CENTER_Y = 0.25
LEFT_CENTER = (PLANE_X, CENTER_Y, CENTER_Z)
RIGHT_CENTER = (PLANE_X, -CENTER_Y, CENTER_Z)
#: Radius of the training circles (m) and the pattern length (samples).
TRAIN_RADIUS = 0.10
TRAIN_LENGTH = 256
#: Revolutions of (left, right) over one pattern: different speeds and directions, so that all
#: 16 combinations of the two hands' quadrants (top/down x left/right) occur.
TRAIN_REVOLUTIONS = (2, -3)


#: Fig. 2b / 6b: the right tool tip moves right to left, 40 cm, at the circle height.
LINE_START = (PLANE_X, -CENTER_Y - 0.20, CENTER_Z)
LINE_END = (PLANE_X, -CENTER_Y + 0.20, CENTER_Z)
#: Fig. 2a / 6a: one static target [left, right]: the two circle centres.
STATIC_TARGET = (LEFT_CENTER, RIGHT_CENTER)


def _check_n(n) -> int:
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n must be a positive int (number of samples), got {n!r}")
    return n


def _check_radius(radius) -> float:
    r = float(radius)
    if not math.isfinite(r) or r < 0:
        raise ValueError(f"radius must be finite and >= 0, got {radius!r}")
    return r


def _point(p, name) -> torch.Tensor:
    t = torch.as_tensor(p, dtype=torch.float64)
    if t.shape != (3,):
        raise ValueError(f"{name} must be a 3-vector (x, y, z), got shape {tuple(t.shape)}")
    if not torch.isfinite(t).all():
        raise ValueError(f"{name} contains NaN or inf")
    return t


def circle_points(center: TensorLike, radius: float, angles: TensorLike) -> torch.Tensor:
    """Points of a circle in the vertical plane through ``center`` (x = const).

    ``p(θ) = center + radius · (0, cos θ, sin θ)``.

    Parameters
    ----------
    center : TensorLike, shape (3,)
        The centre (m).
    radius : float
        The radius (m), >= 0.
    angles : TensorLike, shape (T,)
        The angles θ (rad).

    Returns
    -------
    torch.Tensor, shape (T, 3)
        The points, float64.
    """
    c = _point(center, "center")
    r = _check_radius(radius)
    a = torch.as_tensor(angles, dtype=torch.float64)
    off = torch.stack([torch.zeros_like(a), torch.cos(a), torch.sin(a)], dim=-1)
    return c + r * off


def training_pattern(n: int = TRAIN_LENGTH, radius: float = TRAIN_RADIUS,
                     revolutions: tuple[float, float] = TRAIN_REVOLUTIONS,
                     plane_x: float = PLANE_X,
                     centers: tuple[TensorLike, TensorLike] | None = None) -> torch.Tensor:
    """Fig. 4: concurrent circles of both tool tips.

    Sample k (k = 0..n-1) puts hand h at angle ``θ_h = 2π·revolutions_h·k/n`` on a circle of
    ``radius`` around its centre. The pattern is closed: sample n would be sample 0 again, so it
    repeats smoothly.

    Parameters
    ----------
    n : int, default TRAIN_LENGTH
        Samples.
    radius : float, default TRAIN_RADIUS
        Circle radius (m).
    revolutions : tuple of float, default (2, -3)
        Per hand [left, right]: left two revolutions counter-clockwise (seen from the robot),
        right three clockwise.
    plane_x : float, default PLANE_X
        The x of the circles' plane (centres 0.75 m high, y = ±0.25).
    centers : tuple of TensorLike, optional
        Other circle centres, left (3,) and right (3,) (a robot's workspace; ``plane_x`` is then
        ignored).

    Returns
    -------
    torch.Tensor, shape (n, 2, 3)
        Targets [left, right], float64.
    """
    n = _check_n(n)
    if len(revolutions) != 2 or any(int(v) != v or v == 0 for v in revolutions):
        raise ValueError(f"revolutions must be two non-zero integers (closed pattern), got "
                         f"{revolutions!r}")
    k = torch.arange(n, dtype=torch.float64) / n
    hands = []
    cs = ((plane_x, CENTER_Y, CENTER_Z), (plane_x, -CENTER_Y, CENTER_Z)) if centers is None \
        else centers
    for (c, revs) in zip(cs, revolutions):
        hands.append(circle_points(c, radius, 2 * math.pi * revs * k))
    return torch.stack(hands, dim=1)


def circle(radius: float, center: TensorLike = RIGHT_CENTER, n: int = TRAIN_LENGTH, *,
           revolutions: float = 1.0, phase: float = 0.0,
           left: TensorLike = LEFT_CENTER) -> torch.Tensor:  # fmt: skip
    """Fig. 5 / 7: the right tool tip on a circle, the left one at a fixed target.

    Right: ``center + radius · (0, cos θ, sin θ)``, ``θ = phase + 2π·revolutions·k/n`` (closed
    for an integer number of revolutions). Left: ``left`` at every sample.

    Parameters
    ----------
    radius : float
        Circle radius (m).
    center : TensorLike, shape (3,), default RIGHT_CENTER
        Circle centre (m).
    n : int, default TRAIN_LENGTH
        Samples.
    revolutions : float, default 1.0
        Revolutions over the n samples.
    phase : float, default 0.0
        Start angle (rad).
    left : TensorLike, shape (3,), default LEFT_CENTER
        The left tool tip's fixed target.

    Returns
    -------
    torch.Tensor, shape (n, 2, 3)
        Targets [left, right], float64.
    """
    n = _check_n(n)
    _check_radius(radius)
    if not math.isfinite(revolutions) or not math.isfinite(phase):
        raise ValueError(f"revolutions and phase must be finite, got {revolutions}, {phase}")
    k = torch.arange(n, dtype=torch.float64) / n
    right = circle_points(center, radius, phase + 2 * math.pi * revolutions * k)
    lft = _point(left, "left").expand(n, 3)
    return torch.stack([lft, right], dim=1)


def line(start: TensorLike, end: TensorLike, n: int = 50, *,
         left: TensorLike = LEFT_CENTER) -> torch.Tensor:  # fmt: skip
    """Fig. 2b / 6b: a straight-line motion from ``start`` to ``end`` (both samples included).

    Parameters
    ----------
    start, end : TensorLike, shape (3,) or (2, 3)
        (3,): the right tool tip moves, the left stays at ``left``; (2, 3): both hands move
        [left, right].
    n : int, default 50
        Samples.
    left : TensorLike, shape (3,), default LEFT_CENTER
        The left tool tip's fixed target (for (3,) ends).

    Returns
    -------
    torch.Tensor, shape (n, 2, 3)
        Targets [left, right], float64.
    """
    n = _check_n(n)
    s = torch.as_tensor(start, dtype=torch.float64)
    e = torch.as_tensor(end, dtype=torch.float64)
    if s.shape != e.shape or s.shape not in ((3,), (2, 3)):
        raise ValueError(f"start and end must both have shape (3,) or (2, 3), got "
                         f"{tuple(s.shape)}, {tuple(e.shape)}")
    if not (torch.isfinite(s).all() and torch.isfinite(e).all()):
        raise ValueError("start/end contain NaN or inf")
    w = torch.linspace(0, 1, n, dtype=torch.float64) if n > 1 else torch.zeros(1, dtype=torch.float64)
    if s.shape == (3,):
        right = s + w[:, None] * (e - s)
        return torch.stack([_point(left, "left").expand(n, 3), right], dim=1)
    return s + w[:, None, None] * (e - s)


def static(targets: TensorLike, n: int = 1) -> torch.Tensor:
    """A static target held for n samples.

    Parameters
    ----------
    targets : TensorLike, shape (2, 3)
        [left, right] targets (m).
    n : int, default 1
        Samples.

    Returns
    -------
    torch.Tensor, shape (n, 2, 3)
        The targets repeated, float64.
    """
    n = _check_n(n)
    t = torch.as_tensor(targets, dtype=torch.float64)
    if t.shape != (2, 3):
        raise ValueError(f"targets must have shape (2, 3) [left, right], got {tuple(t.shape)}")
    if not torch.isfinite(t).all():
        raise ValueError("targets contain NaN or inf")
    return t.expand(n, 2, 3).clone()
