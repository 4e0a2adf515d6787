"""The goal stream of goal babbling: goal paths for both hands, tool offsets, exploratory noise.

Rolf, Steil & Gienger, "Online goal babbling for rapid bootstrapping of inverse models in high
dimensions" (ICDL 2011): the learner does not sample postures, it tries to *reach goals* that move
along continuous paths through the workspace; after a path it sometimes returns to its home
posture (in joint space), and its attempts are perturbed by a slowly changing exploratory noise.

``GoalStream`` generates, path by path and fully determined by its seed, everything that does
not depend on the learner, as a ``GoalChunk`` of ``n`` consecutive samples:

* ``goals (n, 2, 3)`` tool-tip goals [left, right] (m, world frame). A path is either
  *circles*: each hand on a circle in the target plane ``x = plane_x`` around its training-pattern
  centre (``LEFT_CENTER``/``RIGHT_CENTER``, centre jittered by ``centre_jitter``), radius
  ``U(0.02, radius)``, a random non-zero integer number of revolutions in [-3, 3] per hand over
  ``U(64, 256)`` samples (the kind of motion of Fig. 4), or a *line*: both hands move straight,
  at ``U(0.5, 1.5)·step`` m per sample, to a new point drawn uniformly in a disk of ``radius``
  around their centre. Every path is preceded by a straight connection from the current goal to
  its first point (same speed), so goals never jump. With probability ``unreachable`` a path is
  a line to points 0.6-0.9 m from the hands' centres in random 3-D directions: out of reach
  (the arm is 0.43 m long) -- the bad-input case.
* ``offsets (n, 2, 3)``: one per path: a Table II training offset chosen uniformly, the right
  hand's perturbed by ``N(0, offset_noise²)`` per axis; the left offset stays ``LEFT_OFFSET``.
* ``noise (n, J)`` (J joints): exploratory perturbation ``E_t(x*) = σ ⊙ (c_t + A_t g_t)``, with
  ``g_t = clip((x*_t - centres) / radius, ±2)`` (6,) the normalised goal and ``c_t (J,)``,
  ``A_t (J, 6)`` (entries scaled by 1/√6) independent Ornstein-Uhlenbeck processes of unit
  stationary variance and per-sample correlation ``noise_corr``:
  ``c_{t+1} = ρ c_t + √(1-ρ²) ξ``. This is the ICDL 2011 perturbation (a random linear function
  of the goal that drifts slowly), so neighbouring goals are perturbed alike.
* ``home (n,)``: 0 on goal samples; on the ``home_steps`` samples of a return to the home posture
  (after a path, with probability ``home_prob``) the fraction ``k/home_steps`` (k = 1..H) of the
  joint-space way from the posture the return started at to the home posture. Goals there are the
  home goal (``home_goal``: where the home posture puts the tool tips), noise 0.
* ``start (n,)`` bool: first sample of a path (its offset just changed: no valid movement
  direction).

Everything is float64; the generator is a private ``torch.Generator`` seeded with ``seed``, so the
same arguments give the same stream (``take(a)`` then ``take(b)`` equals ``take(a + b)``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from torchrc.data import LEFT_CENTER, PLANE_X, RIGHT_CENTER, TRAIN_OFFSETS
from torchrc.types import TensorLike

__all__ = ["MAX_TAKE", "GoalChunk", "GoalStream"]

#: Most samples one ``take`` returns (memory grows linearly with it: ~8 J·7 bytes per sample).
MAX_TAKE = 100_000


@dataclass
class GoalChunk:
    """``n`` consecutive samples of a ``GoalStream`` (see the module docstring)."""

    goals: torch.Tensor    # (n, 2, 3)
    offsets: torch.Tensor  # (n, 2, 3)
    noise: torch.Tensor    # (n, J): one value per joint
    home: torch.Tensor     # (n,) float in [0, 1]
    start: torch.Tensor    # (n,) bool
    unreachable: torch.Tensor  # (n,) bool: sample of an unreachable path

    def __len__(self) -> int:
        return int(self.goals.shape[0])


def _positive(name, v, *, allow_zero=False) -> float:
    v = float(v)
    ok = (v >= 0 if allow_zero else v > 0) and math.isfinite(v)
    if not ok:
        raise ValueError(f"{name} must be finite and {'>= 0' if allow_zero else '> 0'}, got {v}")
    return v


def _fraction(name, v) -> float:
    v = float(v)
    if not (0.0 <= v <= 1.0):
        raise ValueError(f"{name} must be a probability in [0, 1], got {v}")
    return v


class GoalStream:
    """Seeded, endless stream of goal paths, tool offsets and exploratory noise.

    Parameters
    ----------
    noise_scale : (n,) tensor
        Per-joint σ of the exploratory noise (radians, metres for a prismatic joint); ``n`` is
        the robot's number of joints (15 for the ASIMO-like robot).
    home_goal : (2, 3)
        Tool tips of the home posture (default offset); goals start and return there.
    seed : int
        Seed of the private generator.
    step : float
        Mean goal speed of lines and connections (m per sample).
    radius : float
        Radius (m) of the disks around the two centres that lines and circles stay in.
    centre_jitter : float
        Circle centres are drawn uniformly in a disk of this radius around the pattern centres.
    circle_prob : float
        Probability of a circle path (else a line).
    home_prob : float
        Probability of a return home after a path.
    unreachable : float
        Probability of an unreachable path.
    home_steps : int
        Samples of a return to the home posture.
    offset_noise : float
        σ (m) of the right offset's perturbation around the chosen training offset.
    noise_corr : float
        Per-sample correlation ρ of the noise processes, in [0, 1).
    plane_x : float
        x of the target plane (``torchrc.data.PLANE_X``).
    exploration : bool
        False: ``noise`` is all zeros (and the noise processes are not drawn), e.g. to sample the
        goal distribution cheaply.
    centres : (2, 3), optional
        The hands' pattern centres (default ``LEFT_CENTER``, ``RIGHT_CENTER``; a robot's own from
        ``torchrc.data.placement``); their x replaced by ``plane_x``.
    train_offsets : (K, 2, 3), optional
        The offsets paths choose from (default the Table II ``TRAIN_OFFSETS``).
    """

    def __init__(self, noise_scale: TensorLike, home_goal: TensorLike, seed: int = 0, *, step: float = 0.01,
                 radius: float = 0.12, centre_jitter: float = 0.02, circle_prob: float = 0.5,
                 home_prob: float = 0.1, home_steps: int = 10, offset_noise: float = 0.01,
                 noise_corr: float = 0.98, unreachable: float = 0.0, plane_x: float = PLANE_X,
                 exploration: bool = True, centres: TensorLike | None = None,
                 train_offsets: TensorLike | None = None) -> None:
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise ValueError(f"seed must be an int, got {seed!r}")
        self.noise_scale = torch.as_tensor(noise_scale, dtype=torch.float64).clone()
        if self.noise_scale.ndim != 1 or self.noise_scale.numel() < 1 \
                or not torch.isfinite(self.noise_scale).all() or (self.noise_scale < 0).any():
            raise ValueError(f"noise_scale must be one finite value >= 0 per joint (n,), got "
                             f"shape {tuple(self.noise_scale.shape)}")
        self.n_joints = n = int(self.noise_scale.numel())
        self.home_goal = torch.as_tensor(home_goal, dtype=torch.float64).clone()
        if self.home_goal.shape != (2, 3) or not torch.isfinite(self.home_goal).all():
            raise ValueError(f"home_goal must be a finite (2, 3) tensor, got "
                             f"{tuple(self.home_goal.shape)}")
        self.step = _positive("step", step)
        self.radius = _positive("radius", radius)
        self.centre_jitter = _positive("centre_jitter", centre_jitter, allow_zero=True)
        self.circle_prob = _fraction("circle_prob", circle_prob)
        self.home_prob = _fraction("home_prob", home_prob)
        self.unreachable = _fraction("unreachable", unreachable)
        self.offset_noise = _positive("offset_noise", offset_noise, allow_zero=True)
        if isinstance(home_steps, bool) or not isinstance(home_steps, int) or home_steps < 1:
            raise ValueError(f"home_steps must be a positive int, got {home_steps!r}")
        self.home_steps = home_steps
        self.noise_corr = float(noise_corr)
        if not (0.0 <= self.noise_corr < 1.0):
            raise ValueError(f"noise_corr must lie in [0, 1), got {noise_corr}")
        self.plane_x = float(plane_x)
        self.exploration = bool(exploration)
        self.centres = torch.tensor([LEFT_CENTER, RIGHT_CENTER] if centres is None else centres,
                                    dtype=torch.float64).clone()
        self.centres[:, 0] = self.plane_x
        self.train_offsets = (torch.stack(list(TRAIN_OFFSETS.values())) if train_offsets is None
                              else torch.as_tensor(train_offsets)).to(torch.float64).clone()
        if self.centres.shape != (2, 3) or self.train_offsets.ndim != 3 \
                or self.train_offsets.shape[1:] != (2, 3):
            raise ValueError("centres must be (2, 3) and train_offsets (K, 2, 3)")
        self.gen = torch.Generator().manual_seed(seed)
        self._goal = self.home_goal.clone()       # current goal (end of the last path)
        self._c = torch.randn(n, generator=self.gen, dtype=torch.float64)
        self._A = torch.randn(n, 6, generator=self.gen, dtype=torch.float64) / math.sqrt(6)
        self._pending: list[GoalChunk] = []
        self._n_pending = 0

    # ------------------------------------------------------------------ random helpers
    def _u(self, lo=0.0, hi=1.0) -> float:
        return lo + (hi - lo) * float(torch.rand((), generator=self.gen, dtype=torch.float64))

    def _disk(self, r: float) -> torch.Tensor:
        """(3,) offset uniform in a disk of radius r in the target plane (x = 0)."""
        a = 2 * math.pi * self._u()
        rr = r * math.sqrt(self._u())
        return torch.tensor([0.0, rr * math.cos(a), rr * math.sin(a)], dtype=torch.float64)

    def _offset(self) -> torch.Tensor:
        i = int(torch.randint(len(self.train_offsets), (), generator=self.gen))
        o = self.train_offsets[i].clone()
        o[1] += self.offset_noise * torch.randn(3, generator=self.gen, dtype=torch.float64)
        return o

    # ------------------------------------------------------------------ paths
    def _line(self, a: torch.Tensor, b: torch.Tensor, speed: float) -> torch.Tensor:
        """Goals from a (exclusive) to b (inclusive), (2, 3) each, at most ``speed`` m/sample."""
        dist = float(torch.linalg.vector_norm(b - a, dim=-1).max())
        n = max(1, math.ceil(dist / speed))
        w = torch.arange(1, n + 1, dtype=torch.float64) / n
        return a + w[:, None, None] * (b - a)

    def _circles(self) -> torch.Tensor:
        n = int(self._u(64, 257))
        k = torch.arange(n, dtype=torch.float64) / n
        hands = []
        for h in range(2):
            centre = self.centres[h] + self._disk(self.centre_jitter)
            r = self._u(0.02, self.radius)
            revs = int(torch.randint(1, 4, (), generator=self.gen)) * (1 if self._u() < 0.5 else -1)
            phase = 2 * math.pi * self._u()
            th = phase + 2 * math.pi * revs * k
            pts = torch.stack([torch.zeros_like(th), torch.cos(th), torch.sin(th)], -1)
            hands.append(centre + r * pts)
        return torch.stack(hands, dim=1)

    def _path(self) -> GoalChunk:
        """One path (connection + motion), then maybe a return home."""
        offsets = self._offset()
        speed = self.step * self._u(0.5, 1.5)
        far = self._u() < self.unreachable
        if far:
            ends = []
            for h in range(2):
                d = torch.randn(3, generator=self.gen, dtype=torch.float64)
                d = d / torch.linalg.vector_norm(d).clamp_min(1e-12)
                ends.append(self.centres[h] + self._u(0.6, 0.9) * d)
            motion = self._line(self._goal, torch.stack(ends), speed)
        elif self._u() < self.circle_prob:
            circ = self._circles()
            motion = torch.cat([self._line(self._goal, circ[0], speed), circ[1:]])
        else:
            end = torch.stack([self.centres[h] + self._disk(self.radius) for h in range(2)])
            motion = self._line(self._goal, end, speed)
        self._goal = motion[-1].clone()
        n = motion.shape[0]
        noise = self._noise(motion)
        home = torch.zeros(n, dtype=torch.float64)
        start = torch.zeros(n, dtype=torch.bool)
        start[0] = True
        chunk = GoalChunk(motion, offsets.expand(n, 2, 3).clone(), noise, home, start,
                          torch.full((n,), far, dtype=torch.bool))
        if self._u() < self.home_prob:
            H = self.home_steps
            self._goal = self.home_goal.clone()
            back = GoalChunk(self.home_goal.expand(H, 2, 3).clone(), offsets.expand(H, 2, 3).clone(),
                             torch.zeros(H, self.n_joints, dtype=torch.float64),
                             torch.arange(1, H + 1, dtype=torch.float64) / H,
                             torch.zeros(H, dtype=torch.bool), torch.zeros(H, dtype=torch.bool))
            chunk = _cat([chunk, back])
        return chunk

    def _noise(self, goals: torch.Tensor) -> torch.Tensor:
        """(n, 2, 3) goals -> (n, J) perturbations, advancing the OU processes."""
        if not self.exploration:
            return torch.zeros(goals.shape[0], self.n_joints, dtype=torch.float64)
        rho = self.noise_corr
        s = math.sqrt(1 - rho * rho)
        g = ((goals - self.centres) / self.radius).reshape(-1, 6).clamp(-2.0, 2.0)
        n = goals.shape[0]
        J = self.n_joints
        xi_c = s * torch.randn(n, J, generator=self.gen, dtype=torch.float64)
        xi_a = s / math.sqrt(6) * torch.randn(n, J, 6, generator=self.gen, dtype=torch.float64)
        out = torch.empty(n, J, dtype=torch.float64)
        c, A = self._c, self._A
        for t in range(n):
            c = rho * c + xi_c[t]
            A = rho * A + xi_a[t]
            out[t] = c + A @ g[t]
        self._c, self._A = c, A
        return out * self.noise_scale

    # ------------------------------------------------------------------ public
    def take(self, n: int) -> GoalChunk:
        """The next ``n`` samples of the stream.

        Parameters
        ----------
        n : int
            Samples, 1 <= n <= ``MAX_TAKE``.

        Returns
        -------
        GoalChunk
            ``goals``, ``offsets`` (n, 2, 3), ``noise`` (n, J), ``home``, ``start``,
            ``unreachable`` (n,).
        """
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_TAKE:
            raise ValueError(f"n must be a positive int (number of samples, at most {MAX_TAKE}), "
                             f"got {n!r}")
        while self._n_pending < n:
            p = self._path()
            self._pending.append(p)
            self._n_pending += len(p)
        allc = _cat(self._pending)
        out = _slice(allc, 0, n)
        rest = _slice(allc, n, len(allc))
        self._pending = [rest] if len(rest) else []
        self._n_pending = len(rest)
        return out


def _cat(chunks: list[GoalChunk]) -> GoalChunk:
    if len(chunks) == 1:
        return chunks[0]
    return GoalChunk(*(torch.cat([getattr(c, f) for c in chunks]) for f in
                       ("goals", "offsets", "noise", "home", "start", "unreachable")))


def _slice(c: GoalChunk, a: int, b: int) -> GoalChunk:
    return GoalChunk(c.goals[a:b], c.offsets[a:b], c.noise[a:b], c.home[a:b], c.start[a:b],
                     c.unreachable[a:b])
