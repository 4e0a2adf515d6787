"""``GoalBabbling``: learning the tool-parametrised whole-body inverse kinematics without the
analytic controller, by online goal babbling (Rolf, Steil & Gienger 2010, 2011), under Lightning.

The only access to the robot is "execute a posture, observe the tool tips":
``robot.tool_tips(q, offsets)`` (eq. 1), plus its joint limits and names. No controller, no
Jacobian, no ground-truth data. One *chunk* (one Lightning training step) of ``chunk`` samples:

1. the goal stream (``torchrc.babbling.goals.GoalStream``, seeded) gives goals ``x*_t``
   (2, 3), tool offsets ``o_t`` (2, 3), exploratory noise ``E_t`` (15,) and the home-return
   fractions;
2. the learner's inverse estimate ``g(o_t, x*_t)`` (the same ``predict`` the sweeps use, before
   clamping) plus ``E_t`` is the posture tried; on a return home the posture is instead the
   joint-space interpolation from where the return started to ``q_home``; every posture is
   clamped to the joint limits, ``q_t = clamp(...)``, and executed: ``x_t = tool_tips(q_t, o_t)``;
3. each observation gets its efficiency weight ``w_t`` (``torchrc.babbling.efficiency_weights``:
   direction of ``x_t - x_{t-1}`` vs ``x*_t - x*_{t-1}`` times effect size per joint motion);
   ``w = 0`` on a path's first sample (its offset changed) and during a return home, except the
   home posture itself (``home_weight``);
4. the learner learns ``(o_t, x_t) -> q_t`` with weight ``w_t``
   (``ReservoirLearner``: BPDC + IP online;
   ``MLPLearner``: weighted Adam with replay).

Any robot: the learners have one output per joint of ``robot`` (15 for the ASIMO-like robot) and
the goals lie in its workspace (``torchrc.data.placement``: pattern centres, target plane,
scaled offsets). ``chunk`` is at most ``MAX_TAKE`` postures.

``predict(targets, offsets) -> (T, J)`` (the model protocol) is ``clamp(q_home + g(o, e))``, so a
checkpoint goes through ``torchrc.load_model`` and ``torchrc sweep`` unchanged.

Logged: ``babbling/postures`` (executed so far), ``babbling/goal_error`` (mean tool-tip distance
to the goal on the chunk's reachable goal samples, m, with the exploration noise),
``babbling/weight`` (mean w), ``babbling/at_limit`` (fraction of postures with a joint on a
limit), and every ``eval_every`` chunks ``train/tool_tip_error`` -- eq. (6) of ``predict`` on the
training pattern (Fig. 4) with each of the four Table II training offsets, averaged -- with
``train/tool_tip_error/<name>`` per offset; to TensorBoard also as
``postures/tool_tip_error`` with the number of executed postures as the step (the
error-vs-postures curve). ``curve`` keeps ``(postures, error)`` in memory.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import lightning as L
import torch

from torchrc import load_robot, tool_tip_error
from torchrc.babbling.goals import MAX_TAKE, GoalStream
from torchrc.babbling.home import home_vector
from torchrc.babbling.mlp_learner import MLPLearner
from torchrc.babbling.reservoir_learner import ReservoirLearner
from torchrc.babbling.weights import efficiency_weights
from torchrc.data import placement
from torchrc.data.inputs import STD_FLOOR, as_inputs, column_stats
from torchrc.models.checkpoint import CheckpointedModel, count_optimizer_step
from torchrc.models.limits import inward_limits
from torchrc.types import TensorLike

if TYPE_CHECKING:
    from torchrc.robot.kinematics import ToolKinematics

__all__ = ["GoalBabbling", "LEARNERS", "encoding_stats"]

LEARNERS = ("reservoir", "mlp")


def encoding_stats(u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Input encoding of goal-stream inputs u (T, 12): per-column mean, and one *isotropic* std
    per 3-vector (o_left, o_right, e_left, e_right): the RMS of its three column stds.

    Per-column stds (``torchrc.data.inputs.column_stats``) would divide the depth coordinate of the
    targets, which the goals hardly vary (they lie in the target plane), by ~1 mm -- and observed
    tool tips, which do leave the plane, would drive the network 30 std out of range. A vector whose
    columns are all constant (the left offset) gets std 1 (only centred).

    Parameters
    ----------
    u : Tensor, shape (T, 12)
        Goal-stream inputs.

    Returns
    -------
    mean, std : Tensor, shape (12,)
        The encoding.
    """
    mean, std = column_stats(u)
    std = std.clone()
    raw = u.std(dim=0, unbiased=False)
    for k in range(4):
        g = raw[3 * k:3 * k + 3]
        rms = g.square().mean().sqrt()
        std[3 * k:3 * k + 3] = rms if rms >= STD_FLOOR else 1.0
    return mean, std


class GoalBabbling(CheckpointedModel, L.LightningModule):
    """Online goal babbling of the two-handed, tool-parametrised inverse kinematics.

    Parameters
    ----------
    learner : {"reservoir", "mlp"}
        ``"reservoir"`` (BPDC + IP) or ``"mlp"`` (weighted Adam).
    robot : str, default "asimo"
        Robot name or URDF path (``torchrc.load_robot``).
    seed : int, default 0
        Seeds the goal stream and the learner's weights.
    chunk : int, default 500
        Executed postures per training step.
    total_postures : int, optional
        Postures the learning-rate schedules span; default: what the trainer will run
        (``max_epochs`` x batches per epoch x ``chunk``), or 100000 without a trainer.
    noise : float, default 0.02
        Exploratory noise σ_j = noise x (range of joint j).
    noise_corr : float, default 0.98
        ``GoalStream``'s ``noise_corr``.
    step : float, default 0.01
        ``GoalStream``'s ``step``.
    radius : float, default 0.12
        ``GoalStream``'s ``radius``.
    centre_jitter : float, default 0.02
        ``GoalStream``'s ``centre_jitter``.
    circle_prob : float, default 0.5
        ``GoalStream``'s ``circle_prob``.
    home_prob : float, default 0.1
        ``GoalStream``'s ``home_prob``.
    home_steps : int, default 10
        ``GoalStream``'s ``home_steps``.
    offset_noise : float, default 0.01
        ``GoalStream``'s ``offset_noise``.
    unreachable : float, default 0.0
        ``GoalStream``'s ``unreachable``.
    eff_scale : float, default 0.2
        ``s`` of the efficiency weight (m/rad).
    home_weight : float, default 1.0
        Weight of the home posture observation at the end of a return.
    reject_distance : float or None, default 0.2
        If set (m), observations whose tool tip ended farther than this from its goal (either
        hand) get weight 0: attempts at goals the learner cannot approach (out of reach) are
        not learned from (on reachable goals it hardly triggers; docs/babbling.md). None: every
        observation is weighted by efficiency alone.
    home_posture : dict of str to float, optional
        Joint name -> value, overrides of ``HOME_POSTURE``.
    eval_every : int, default 10
        Chunks between the eq. (6) evaluations.
    n_reservoir : int, default 500
        ``ReservoirLearner``'s ``n_reservoir``.
    settle_steps : int, default 30
        ``ReservoirLearner``'s ``settle_steps``.
    state_range : float, default 0.1
        ``ReservoirLearner``'s ``state_range``.
    bpdc_lr : tuple of (float, float), default (0.25, 0.03)
        ``ReservoirLearner``'s ``bpdc_lr``.
    ip_lr : tuple of (float, float) or None, default (0.025, 1e-4)
        ``ReservoirLearner``'s ``ip_lr``.
    eps : float, default 0.002
        ``ReservoirLearner``'s ``eps``.
    mu : float, default 0.1
        ``ReservoirLearner``'s ``mu``.
    input_gain : float, default 0.1
        ``ReservoirLearner``'s ``input_gain``.
    mlp_hidden : tuple of int, default (256, 256)
        ``MLPLearner``'s ``hidden``.
    mlp_lr : float, default 3e-3
        ``MLPLearner``'s ``lr``.
    mlp_lr_end : float, default 3e-4
        ``MLPLearner``'s ``lr_end``.
    mlp_batch : int, default 64
        ``MLPLearner``'s ``batch``.
    mlp_steps : int, default 8
        ``MLPLearner``'s ``steps``.
    mlp_buffer : int, default 20000
        ``MLPLearner``'s ``buffer``.
    peer : bool, default False
        Also train a *passive* MLP peer (``self.peer``, an ``MLPLearner`` with the
        ``mlp_*`` settings) on exactly this learner's weighted observations; it never executes
        anything. Its eq. (6) error is logged as ``peer/tool_tip_error``
        (``peer_training_error``, ``peer_curve``); ``predict`` stays the learner's.

    Raises
    ------
    ValueError
        An unknown learner or a ``chunk``/``eval_every`` that is not a positive int.
    """

    def __init__(self, learner: str = "reservoir", robot: str = "asimo", seed: int = 0,
                 chunk: int = 500, total_postures: int | None = None, noise: float = 0.02,
                 noise_corr: float = 0.98, step: float = 0.01, radius: float = 0.12,
                 centre_jitter: float = 0.02, circle_prob: float = 0.5, home_prob: float = 0.1,
                 home_steps: int = 10, offset_noise: float = 0.01, unreachable: float = 0.0,
                 eff_scale: float = 0.2, home_weight: float = 1.0,
                 reject_distance: float | None = 0.2,
                 home_posture: dict[str, float] | None = None, eval_every: int = 10,
                 n_reservoir: int = 500, settle_steps: int = 30, state_range: float = 0.1,
                 bpdc_lr: tuple[float, float] = (0.25, 0.03),
                 ip_lr: tuple[float, float] | None = (0.025, 0.0001), eps: float = 0.002,
                 mu: float = 0.1, input_gain: float = 0.1,
                 mlp_hidden: tuple[int, ...] = (256, 256), mlp_lr: float = 3e-3,
                 mlp_lr_end: float = 3e-4, mlp_batch: int = 64, mlp_steps: int = 8,
                 mlp_buffer: int = 20000, peer: bool = False) -> None:
        super().__init__()
        if learner not in LEARNERS:
            raise ValueError(f"learner must be one of {LEARNERS}, got {learner!r}")
        for name, v in (("chunk", chunk), ("eval_every", eval_every)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be a positive int, got {v!r}")
        if chunk > MAX_TAKE:
            raise ValueError(f"chunk must be at most {MAX_TAKE} postures (memory grows with it; "
                             f"use more training steps instead), got {chunk}")
        if total_postures is not None and (not isinstance(total_postures, int) or total_postures < 1):
            raise ValueError(f"total_postures must be a positive int or None, got {total_postures!r}")
        if not (noise >= 0 and noise < float("inf")):
            raise ValueError(f"noise must be finite and >= 0, got {noise}")
        if not (home_weight >= 0 and home_weight <= 1):
            raise ValueError(f"home_weight must lie in [0, 1], got {home_weight}")
        if reject_distance is not None and not (0 < reject_distance < float("inf")):
            raise ValueError(f"reject_distance must be finite and > 0 or None, got {reject_distance}")
        if not (eff_scale > 0 and eff_scale < float("inf")):
            raise ValueError(f"eff_scale must be finite and > 0, got {eff_scale}")
        self.save_hyperparameters()
        self.automatic_optimization = False
        self._robot = load_robot(robot)
        self._ws = placement(self._robot)   # the robot's workspace (the paper's for ASIMO)
        J = self._robot.dof
        home = home_vector(self._robot, home_posture)
        self.register_buffer("home", home.float())
        lo, hi = inward_limits(self._robot.lower, self._robot.upper, torch.float32)
        self.register_buffer("lower", lo)     # float32, rounded inwards: never past the limits
        self.register_buffer("upper", hi)
        self.register_buffer("postures", torch.zeros((), dtype=torch.long))
        self.register_buffer("encoded", torch.zeros((), dtype=torch.bool))
        span = (self._robot.upper - self._robot.lower).float()
        if learner == "reservoir":
            self.learner = ReservoirLearner(n_reservoir, seed, settle_steps, state_range,
                                            bpdc_lr, ip_lr, eps, mu, input_gain, n_joints=J)
        else:
            self.learner = MLPLearner(0.5 * span, mlp_hidden, seed, mlp_lr, mlp_lr_end,
                                      mlp_batch, mlp_steps, mlp_buffer)
        self.peer = None
        if peer:
            self.peer = MLPLearner(0.5 * span, mlp_hidden, seed, mlp_lr, mlp_lr_end, mlp_batch,
                                   mlp_steps, mlp_buffer)
        self.peer_curve: list[tuple[int, float]] = []
        home_goal = self._robot.tool_tips(home, self._ws.train_offsets["default"].to(home))
        self.stream = GoalStream(noise * span.double(), home_goal, seed,
                                 **self._stream_kwargs(unreachable))
        self._prev = None  # (goal, x, q) of the last executed sample
        self._anchor = None  # posture a return home started from
        self.curve: list[tuple[int, float]] = []
        self.history: list[dict] = []  # per chunk: postures, goal_error, weight, at_limit

    def _stream_kwargs(self, unreachable: float) -> dict:
        hp = self.hparams
        ws = self._ws
        return dict(step=hp.step, radius=hp.radius, centre_jitter=hp.centre_jitter,
                    circle_prob=hp.circle_prob, home_prob=hp.home_prob, home_steps=hp.home_steps,
                    offset_noise=hp.offset_noise, noise_corr=hp.noise_corr,
                    unreachable=unreachable, plane_x=ws.plane_x,
                    centres=[ws.left_center, ws.right_center],
                    train_offsets=torch.stack(list(ws.train_offsets.values())))

    @property
    def robot(self) -> ToolKinematics:
        """The robot (``ToolKinematics``) the learner babbles with."""
        return self._robot

    # ------------------------------------------------------------------ protocol
    @torch.no_grad()
    def predict(self, targets: TensorLike, offsets: TensorLike) -> torch.Tensor:
        """Joint angles ``q_hat = clamp(q_home + g(o, e))``.

        Parameters
        ----------
        targets : TensorLike, shape (T, 2, 3)
            Tool-tip targets (m).
        offsets : TensorLike, shape (T, 2, 3) or (2, 3)
            Tool offsets (m).

        Returns
        -------
        Tensor, shape (T, n_joints)
            Joint angles, clamped to the limits.
        """
        q = self.home + self.learner.estimate(targets, offsets).to(self.home)
        return torch.clamp(q, self.lower, self.upper)

    # ------------------------------------------------------------------ babbling
    def prepare(self, total: int | None = None) -> None:
        """Input encoding from the goal distribution (once) and the learner's schedules.

        Parameters
        ----------
        total : int, optional
            Postures of the whole run (default ``total_postures``).
        """
        if not bool(self.encoded):
            hp = self.hparams
            stats = GoalStream(torch.zeros(self._robot.dof, dtype=torch.float64),
                               self.stream.home_goal,
                               hp.seed + 1, exploration=False, **self._stream_kwargs(0.0))
            c = stats.take(20000)
            stats = encoding_stats(as_inputs(c.goals, c.offsets, dtype=torch.float32))
            self.learner.set_encoding(*stats)
            if self.peer is not None:
                self.peer.set_encoding(*stats)
            self.encoded.fill_(True)
        total = total or self.hparams.total_postures or 100_000
        self.learner.plan(int(total))
        if self.peer is not None:
            self.peer.plan(int(total))

    @torch.no_grad()
    def babble(self, n: int | None = None) -> dict:
        """Execute, observe and learn postures.

        Parameters
        ----------
        n : int, optional
            Postures (default ``chunk``).

        Returns
        -------
        dict
            The chunk's ``goals, offsets, q, x, w, w_dir, w_eff`` (float64 tensors) and
            ``goal_error`` (m).
        """
        if not self.learner.planned:
            self.prepare()
        c = self.stream.take(n or self.hparams.chunk)
        robot = self._robot
        home = self.home.double()
        q = home + self.learner.estimate(c.goals, c.offsets).double() + c.noise
        if self._prev is None:
            x0 = robot.tool_tips(home, c.offsets[0])
            self._prev = (self.stream.home_goal.clone(), x0, home.clone())
        going_home = c.home > 0
        if going_home.any():
            last_q = self._prev[2]
            was_home = self._anchor is not None
            for t in range(len(c)):
                if going_home[t]:
                    if not was_home:
                        self._anchor = (q[t - 1] if t > 0 else last_q).clone()
                    q[t] = self._anchor + c.home[t] * (home - self._anchor)
                    was_home = True
                else:
                    was_home = False
                    q[t] = torch.clamp(q[t], robot.lower, robot.upper)
            if not bool(going_home[-1]) or float(c.home[-1]) >= 1.0:
                self._anchor = None
        q = robot.clamp(q)
        x = robot.tool_tips(q, c.offsets)
        g_prev = torch.cat([self._prev[0][None], c.goals[:-1]])
        x_prev = torch.cat([self._prev[1][None], x[:-1]])
        q_prev = torch.cat([self._prev[2][None], q[:-1]])
        w, w_dir, w_eff = efficiency_weights(g_prev, c.goals, x_prev, x, q_prev, q,
                                             self.hparams.eff_scale)
        w = torch.where(c.start | going_home, torch.zeros_like(w), w)
        if self.hparams.reject_distance is not None:
            miss = (x - c.goals).norm(dim=-1).amax(-1) > self.hparams.reject_distance
            w = torch.where(miss, torch.zeros_like(w), w)
        w = torch.where(c.home >= 1.0, torch.full_like(w, self.hparams.home_weight), w)
        if not (torch.isfinite(q).all() and torch.isfinite(x).all() and torch.isfinite(w).all()):
            raise FloatingPointError("goal babbling produced NaN/inf postures or observations")
        loss = self.learner.learn(x, c.offsets, q - home, w)
        if self.peer is not None:
            self.peer.learn(x, c.offsets, q - home, w)
        self._prev = (c.goals[-1].clone(), x[-1].clone(), q[-1].clone())
        self.postures += len(c)
        reach = ~(going_home | c.unreachable)
        dist = (x - c.goals).norm(dim=-1).mean(-1)
        at_limit = ((q <= robot.lower + 1e-9) | (q >= robot.upper - 1e-9)).any(-1)
        out = dict(goals=c.goals, offsets=c.offsets, q=q, x=x, w=w, w_dir=w_dir, w_eff=w_eff,
                   home=c.home, unreachable=c.unreachable, loss=loss,
                   goal_error=float(dist[reach].mean()) if reach.any() else float("nan"),
                   at_limit=float(at_limit.double().mean()))
        self.history.append(dict(postures=int(self.postures), goal_error=out["goal_error"],
                                 weight=float(w.mean()), at_limit=out["at_limit"], loss=loss))
        return out

    @torch.no_grad()
    def training_error(self) -> dict[str, float]:
        """Eq. (6) of ``predict`` on the training pattern with each training offset (m)."""
        pattern = self._ws.training_pattern()
        out = {}
        for name, o in self._ws.train_offsets.items():
            out[name] = tool_tip_error(self._robot, self.predict(pattern, o), pattern, o)
        return out

    @torch.no_grad()
    def peer_training_error(self) -> dict[str, float]:
        """Eq. (6) of the passive MLP peer on the training pattern, per training offset (m)."""
        if self.peer is None:
            raise ValueError("this GoalBabbling has no peer (construct it with peer=True)")
        pattern = self._ws.training_pattern()
        out = {}
        for name, o in self._ws.train_offsets.items():
            q = torch.clamp(self.home + self.peer.estimate(pattern, o).to(self.home), self.lower,
                            self.upper)
            out[name] = tool_tip_error(self._robot, q, pattern, o)
        return out

    # ------------------------------------------------------------------ Lightning
    def configure_optimizers(self):
        return None  # non-gradient / internal optimizers, stepped in ``babble``

    def on_train_start(self) -> None:
        total = self.hparams.total_postures
        if total is None:
            total = int(self.trainer.estimated_stepping_batches) * self.hparams.chunk
        self.prepare(total)

    def training_step(self, batch, batch_idx):
        out = self.babble()
        count_optimizer_step(self)
        n = int(self.postures)
        self.log("babbling/postures", float(n), on_step=True, prog_bar=True)
        self.log("babbling/goal_error", out["goal_error"], on_step=True, prog_bar=True)
        self.log("babbling/weight", float(out["w"].mean()), on_step=True)
        self.log("babbling/at_limit", out["at_limit"], on_step=True)
        step = self.global_step
        last = (self.trainer.is_last_batch and self.current_epoch + 1 == self.trainer.max_epochs)
        if step % self.hparams.eval_every == 0 or last:
            errs = self.training_error()
            err = sum(errs.values()) / len(errs)
            self.curve.append((n, err))
            self.log("train/tool_tip_error", err, on_step=True, prog_bar=True)
            for k, v in errs.items():
                self.log(f"train/tool_tip_error/{k}", v, on_step=True)
            exp = getattr(self.logger, "experiment", None)
            if exp is not None and hasattr(exp, "add_scalar"):
                exp.add_scalar("postures/tool_tip_error", err, n)
                exp.add_scalar("postures/goal_error", out["goal_error"], n)
            if self.peer is not None:
                perr = self.peer_training_error()
                pe = sum(perr.values()) / len(perr)
                self.peer_curve.append((n, pe))
                self.log("peer/tool_tip_error", pe, on_step=True)
                if exp is not None and hasattr(exp, "add_scalar"):
                    exp.add_scalar("postures/peer_tool_tip_error", pe, n)
        return None
