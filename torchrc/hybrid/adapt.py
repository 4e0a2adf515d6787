"""Feedback-error learning: the network keeps learning from its own refined answers.

Kawato's feedback-error learning, as the paper's outlook (section V.A) proposes: while the hybrid
loop runs, the refined posture ``q*(t)`` (feed-forward guess + feedback refinement,
``HybridIK``) is the teacher of the feed-forward network, so its guess
improves with use — no analytic-controller data, no offline retraining::

    q_ff(t) = network step on u(t) = [o(t), x*(t)]     (the network runs continuously)
    q*(t)   = refine(q_ff(t), x*(t), o(t))               up to ``steps`` controller steps
    update  the network towards q*(t)                    BPDC + IP (reservoir) or one optimizer
                                                         step on |q_ff - q*|² (GRU, MLP)

* ``ReservoirAdapter`` — the reservoir's own online rules: the output error
  ``e(t) = q_ff(t) - q*(t)`` is recorded on the network's last step
  (``torchrc.Reservoir.record_target``), then ``BPDC.step()`` and
  ``IntrinsicPlasticity.step()`` with constant rates. Without forgetting: ``readout="rls",
  protect=old_skills`` — recursive least squares on the output rows whose prior is the old
  skills' presynaptic second moment (``torchrc.optim.ReadoutRLS``,
  ``torchrc.hybrid.skill_moment``): the stream is fitted jointly with "keep the old
  answers"; ``protect=`` with BPDC projects each update (OWM, ``torchrc.optim.OutputProjection``).
  ``adapter_for`` (what ``adapt=True`` uses) makes the no-forgetting rule the default: RLS
  with the model's own training skill as prior (``trained_skill``).
* ``GradientAdapter`` — the fair peer for gradient-trained models (the GRU, the MLP): one
  Adam (or SGD) step per sample on the normalised squared error, truncated to the current step.

Both return the refined trajectory and keep ``history`` (the feed-forward error per sample before
refinement, eq. 6 in metres; the last ``history_size`` samples) for curves. An update that makes
the weights non-finite raises ``FloatingPointError`` after restoring the weights from before it.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from torchrc.data.inputs import as_inputs, offset_segments, split_inputs
from torchrc.hybrid.protect import SkillMoment, skill_moment
from torchrc.optim import BPDC, IntrinsicPlasticity, OutputProjection, ReadoutRLS
from torchrc.robot.metrics import tool_tip_distances

__all__ = ["GradientAdapter", "ReservoirAdapter", "adapter_for", "runner_for", "trained_skill"]

#: samples of ``history`` kept by default (older ones are dropped)
HISTORY_SIZE = 100_000


class _Adapter:
    """Shared loop: feed-forward step, refinement, update; records the feed-forward error.

    ``rehearsal``: optional ``(targets (R, 2, 3), offsets (R, 2, 3) or (2, 3))`` of earlier
    skills (e.g. the training pattern with the training offsets — inputs only, no joint data).
    When given, the model runs a second state copy on it in lock-step (batch 2), the feedback
    loop refines that copy's answer too, and the update is the mean over both: the teacher of
    the old skill is again the model's own refined answer (pseudo-rehearsal), which keeps the
    adaptation from overwriting it.

    ``reset_every``: reset and settle the model (the ``predict`` protocol, ``begin``) every
    that many samples, so that it also learns from the transient after a reset. Without it the
    model runs continuously: it learns the stream's own state trajectory, and a recurrent
    network can come out bistable — right while it keeps running, but ``model.predict`` (which
    starts from a reset) can settle on another attractor (measured: reservoir seed 1 on the
    20 cm x-tool, 0.08 cm in the stream, 29 cm from a reset; ``docs/hybrid.md``). None: never
    (the default: one continuous run, as a control loop).

    ``history_size``: how many samples ``history`` keeps (the newest; None: all).
    """

    def __init__(self, rehearsal=None, reset_every: int | None = None,
                 history_size: int | None = HISTORY_SIZE) -> None:
        if reset_every is not None and (isinstance(reset_every, bool)
                                        or not isinstance(reset_every, int) or reset_every < 1):
            raise ValueError(f"reset_every must be None or an int >= 1, got {reset_every!r}")
        if history_size is not None and (isinstance(history_size, bool)
                                         or not isinstance(history_size, int) or history_size < 1):
            raise ValueError(f"history_size must be None or an int >= 1, got {history_size!r}")
        self.history: list[float] = []     # eq. (6) error of q_ff per sample (m), stream only
        self.history_size = history_size
        self.record = True                  # keep ``history`` (one extra FK per sample)
        self.started = False
        self.reset_every = reset_every
        self._rehearsal = rehearsal
        self._r_index = 0
        self._since_reset = 0

    @property
    def batch(self) -> int:
        return 1 if self._rehearsal is None else 2

    def begin(self, u0: torch.Tensor) -> None:
        """Reset and settle the model on the first inputs u0 (B, 12) (the predict protocol)."""
        raise NotImplementedError

    def forward_step(self, u_t: torch.Tensor) -> torch.Tensor:
        """u_t (B, 12) -> q_ff (B, n)."""
        raise NotImplementedError

    def update(self, q_star: torch.Tensor) -> None:
        """Learn from the teachers q* (B, n) for the last forward step."""
        raise NotImplementedError

    def guarded(self) -> list[torch.Tensor]:
        """The tensors an update changes (restored if it makes them non-finite)."""
        raise NotImplementedError

    def safe_update(self, q_star: torch.Tensor) -> None:
        """``update``, rolled back (and ``FloatingPointError`` raised) if it diverges."""
        ts = self.guarded()
        saved = [t.detach().clone() for t in ts]
        try:
            self.update(q_star)
            if not all(bool(torch.isfinite(t).all()) for t in ts):
                raise FloatingPointError("the online update made the weights non-finite")
        except FloatingPointError:
            with torch.no_grad():
                for t, v in zip(ts, saved):
                    t.copy_(v)
            raise

    def record_error(self, e: float) -> None:
        """Append one sample to ``history``, dropping the oldest beyond ``history_size``."""
        h = self.history
        h.append(e)
        cap = self.history_size
        if cap is not None and len(h) > cap + max(1, cap // 8):    # trim in chunks
            del h[:len(h) - cap]

    def track(self, hybrid, targets, offsets, *, steps: int | None = None) -> torch.Tensor:
        """Adaptive tracking: targets (T, 2, 3), offsets (T, 2, 3) or (2, 3) -> q* (T, n)."""
        rb = hybrid.robot
        u = as_inputs(targets, offsets, dtype=rb.dtype, device=rb.device)
        if self._rehearsal is not None and not isinstance(self._rehearsal, torch.Tensor):
            self._rehearsal = as_inputs(*self._rehearsal, dtype=rb.dtype, device=rb.device)
        T = u.shape[0]
        xs, ds = split_inputs(u)
        qs, res, taken = [], [], []
        for t in range(T):
            ub = self._batch_inputs(u[t])
            if not self.started or (self.reset_every is not None
                                    and self._since_reset >= self.reset_every):
                self.begin(ub)
                self.started, self._since_reset = True, 0
            self._since_reset += 1
            x, d = split_inputs(ub) if self._rehearsal is not None else (xs[t:t + 1], ds[t:t + 1])
            q_ff = self.forward_step(ub).to(rb.dtype)     # refine clamps it to the limits
            if self.record:
                q_ff = rb.clamp(q_ff)
                e = tool_tip_distances(rb, q_ff[:1], x[:1], d[:1]).mean()
                self.record_error(float(e))
            r = hybrid.refine(q_ff, x, d, steps=steps)
            qs.append(r.q[:1])
            res.append(r.residual[:1])
            taken.append(r.steps[:1])
            self.safe_update(r.q)
            self._r_index += 1
        hybrid.last_residual, hybrid.last_steps = torch.cat(res), torch.cat(taken)
        return torch.cat(qs)

    def _batch_inputs(self, u_t: torch.Tensor) -> torch.Tensor:
        if self._rehearsal is None:
            return u_t[None]
        r = self._rehearsal[self._r_index % self._rehearsal.shape[0]]
        return torch.stack([u_t, r])


class ReservoirAdapter(_Adapter):
    """Online learning of a model holding a ``torchrc.Reservoir`` as ``model.reservoir``.

    Parameters
    ----------
    model : torch.nn.Module
        Holds the network as ``model.reservoir``.
    bpdc_lr : float or None, default 0.01
        BPDC's constant rate (None: no BPDC).
    ip_lr : float or None
        IP's constant rate (None: off).
    eps, mu : float
        As Table I.
    rehearsal : tuple, optional
        Pseudo-rehearsal inputs (see ``_Adapter``).
    readout : {"bpdc", "rls"}, default "bpdc"
        The rule for the connections into the outputs (below).
    protect : tuple, sequence of tuple or SkillMoment, optional
        Skills to keep (below).
    owm_alpha : float, default 1e-3
        Plasticity of the OWM projection (BPDC with ``protect``).
    rls_delta : float, default 0.01
        RLS ridge.
    prior_weight : float, default 1.0
        Weight per old sample of the RLS prior.
    reset_every : int, optional
        Reset and settle every that many samples (None: one continuous run).
    history_size : int, optional
        Samples of ``history`` kept (None: all).

    Raises
    ------
    TypeError
        A model without ``.reservoir``.
    ValueError
        An unknown ``readout``, a bad ``reset_every`` or ``history_size``.

    ``readout``: the rule for the connections into the outputs,

    * ``"bpdc"`` (default): BPDC with the constant rate ``bpdc_lr``. With ``protect``, every
      BPDC update is projected onto the directions the protected skills do not excite (OWM,
      ``torchrc.optim.OutputProjection``, plasticity ``owm_alpha``).
    * ``"rls"``: recursive least squares (``torchrc.optim.ReadoutRLS``, ridge
      ``rls_delta``); with ``protect`` its prior is the protected skills' presynaptic second
      moment, weighted ``prior_weight`` per old sample, i.e. the rows minimise the squared
      error on the stream plus ``prior_weight`` times the squared change of the old answers.
      ``bpdc_lr`` is not used.

    ``protect``: skills to keep, ``(targets, offsets)`` or a sequence of such pairs (e.g. the
    training pattern with each training offset; inputs only, no joint data), run once through
    the network at construction (``torchrc.hybrid.skill_moment``); or a precomputed
    ``SkillMoment``. ``ip_lr``: IP with a constant rate (``None``: off);
    ``eps``, ``mu`` as Table I. The network runs continuously (``reset_every`` None) or is reset
    and settled every ``reset_every`` samples (see ``_Adapter``; recommended with
    ``readout="rls"`` when ``model.predict`` is used afterwards); ``model.predict`` afterwards
    uses the adapted weights.
    """

    READOUTS = ("bpdc", "rls")

    def __init__(self, model: torch.nn.Module, *, bpdc_lr: float | None = 0.01,
                 ip_lr: float | None = None, eps: float = 0.002, mu: float = 0.1,
                 rehearsal: tuple | None = None, readout: str = "bpdc",
                 protect: tuple | Sequence[tuple] | SkillMoment | None = None,
                 owm_alpha: float = 1e-3, rls_delta: float = 0.01,
                 prior_weight: float = 1.0, reset_every: int | None = None,
                 history_size: int | None = HISTORY_SIZE) -> None:  # fmt: skip
        super().__init__(rehearsal, reset_every, history_size)
        net = getattr(model, "reservoir", None)
        if net is None:
            raise TypeError(f"{type(model).__name__} has no .reservoir to adapt")
        if readout not in self.READOUTS:
            raise ValueError(f"readout must be one of {self.READOUTS}, got {readout!r}")
        self.model, self.net, self.readout = model, net, readout
        moment = None
        if protect is not None:
            moment = protect if isinstance(protect, SkillMoment) else skill_moment(net, protect)
        self.bpdc = self.rls = self.projection = None
        if readout == "rls":
            self.rls = ReadoutRLS(net, delta=rls_delta, prior=moment, prior_weight=prior_weight)
        elif bpdc_lr:
            self.bpdc = BPDC(net, lr=bpdc_lr, eps=eps)
            if moment is not None:
                self.projection = OutputProjection(net, moment, alpha=owm_alpha)
        self.ip = IntrinsicPlasticity(net, lr=ip_lr, mu=mu) if ip_lr else None

    def begin(self, u0: torch.Tensor) -> None:
        """Reset and settle the model on the first inputs (the predict protocol).

        Parameters
        ----------
        u0 : torch.Tensor, shape (B, 12)
            The first inputs.
        """
        net = self.net
        net.reset_state(u0.shape[0])
        with torch.no_grad():
            for _ in range(net.settle_steps):
                net.step(u0.to(net.dtype))

    def forward_step(self, u_t: torch.Tensor) -> torch.Tensor:
        """One feed-forward step.

        Parameters
        ----------
        u_t : torch.Tensor, shape (B, 12)
            Inputs of this sample.

        Returns
        -------
        torch.Tensor, shape (B, n)
            The feed-forward answer q_ff.
        """
        return self.net.step(u_t.to(self.net.dtype))

    def guarded(self) -> list[torch.Tensor]:
        """The tensors an update changes (restored if it makes them non-finite).

        Returns
        -------
        list of torch.Tensor
        """
        net = self.net
        return [net.weight[:, :net.n_outputs], net.gain, net.bias]

    def update(self, q_star: torch.Tensor) -> None:
        """Learn from the teachers for the last forward step.

        Parameters
        ----------
        q_star : torch.Tensor, shape (B, n)
            The refined answers.
        """
        if self.bpdc is None and self.rls is None and self.ip is None:
            return                          # learning off: the plain control loop
        self.net.record_target(q_star.to(self.net.dtype))
        if self.rls is not None:
            self.rls.step()
        if self.bpdc is not None:
            before = self.projection.snapshot() if self.projection is not None else None
            self.bpdc.step()
            if before is not None:
                self.projection.apply_(before)
        if self.ip is not None:
            self.ip.step()


class GradientAdapter(_Adapter):
    """One optimizer step per sample on ``|(q_ff - q*) / q_std|²``.

    GRU via ``reset``/``step``, feed-forward models via ``predict_u``; the recurrent state is
    detached after each step.

    Parameters
    ----------
    model : torch.nn.Module
        The model (its trainable parameters are adapted).
    lr : float, default 1e-4
        Learning rate.
    optimizer : {"adam", "sgd"}, default "adam"
        The optimizer.
    rehearsal : tuple, optional
        Pseudo-rehearsal inputs (see ``_Adapter``).
    reset_every : int, optional
        Reset and settle every that many samples (None: one continuous run).
    history_size : int, optional
        Samples of ``history`` kept (None: all).

    Raises
    ------
    TypeError
        Not a module, or no trainable parameters.
    ValueError
        An unknown optimizer.
    """

    def __init__(self, model: torch.nn.Module, *, lr: float = 1e-4, optimizer: str = "adam",
                 rehearsal: tuple | None = None, reset_every: int | None = None,
                 history_size: int | None = HISTORY_SIZE) -> None:
        super().__init__(rehearsal, reset_every, history_size)
        if not isinstance(model, torch.nn.Module):
            raise TypeError(f"{type(model).__name__} is not a torch.nn.Module")
        self.model = model
        params = [p for p in model.parameters() if p.requires_grad]
        if not params:
            raise TypeError(f"{type(model).__name__} has no trainable parameters")
        opt = {"adam": torch.optim.Adam, "sgd": torch.optim.SGD}.get(optimizer)
        if opt is None:
            raise ValueError(f"optimizer must be 'adam' or 'sgd', got {optimizer!r}")
        self.opt = opt(params, lr=lr)
        self._params = params
        self.recurrent = hasattr(model, "step") and hasattr(model, "reset")
        self._q = None

    def begin(self, u0: torch.Tensor) -> None:
        """Reset and settle the model on the first inputs (the predict protocol).

        Parameters
        ----------
        u0 : torch.Tensor, shape (B, 12)
            The first inputs.
        """
        m = self.model
        m.eval()
        if self.recurrent:
            m.reset(u0.shape[0])
            with torch.no_grad():
                for _ in range(getattr(m, "settle_steps", 0)):
                    m.step(u0.to(m.dtype))

    def forward_step(self, u_t: torch.Tensor) -> torch.Tensor:
        """One feed-forward step.

        Parameters
        ----------
        u_t : torch.Tensor, shape (B, 12)
            Inputs of this sample.

        Returns
        -------
        torch.Tensor, shape (B, n)
            The feed-forward answer q_ff.
        """
        m = self.model
        with torch.enable_grad():
            u = u_t.to(m.dtype)
            self._q = m.step(u) if self.recurrent else m.predict_u(u)
        return self._q.detach()

    def update(self, q_star: torch.Tensor) -> None:
        """Learn from the teachers for the last forward step.

        Parameters
        ----------
        q_star : torch.Tensor, shape (B, n)
            The refined answers.
        """
        m = self.model
        scale = getattr(m, "q_std", None)
        err = self._q - q_star.to(self._q.dtype)
        if scale is not None:
            err = err / scale
        loss = err.square().mean()
        self.opt.zero_grad()
        loss.backward()
        self.opt.step()
        if self.recurrent:
            m.detach_state()

    def guarded(self) -> list[torch.Tensor]:
        """The tensors an update changes (restored if it makes them non-finite).

        Returns
        -------
        list of torch.Tensor
        """
        return self._params


class _FeedForward:
    """The per-sample answer of a model without an online rule (``predict`` on one sample)."""

    def __init__(self, model) -> None:
        self.model = model

    def begin(self, u0) -> None:
        pass

    def forward_step(self, u_t):
        x, d = split_inputs(u_t)
        return torch.as_tensor(self.model.predict(x, d))


def trained_skill(model: torch.nn.Module) -> list:
    """The skill a model was trained on.

    Its training inputs if the model carries them (``model.skill_inputs`` (T, 12), saved in its
    checkpoint), else the paper's training set of its robot (the placed training pattern with
    each training offset).

    Parameters
    ----------
    model : torch.nn.Module
        A trained model (``skill_inputs`` or ``robot_name``).

    Returns
    -------
    list of tuple
        ``(targets (T, 2, 3), offsets (T, 2, 3) or (2, 3))``, one pair per training offset.
    """
    u = getattr(model, "skill_inputs", None)
    if u is not None:
        u = torch.as_tensor(u, dtype=torch.float64)
        return [split_inputs(u[s]) for s in offset_segments(u)]
    from torchrc.data.workspace import placement
    from torchrc.robot import load_robot

    ws = placement(load_robot(model.robot_name))
    pattern = ws.training_pattern()
    return [(pattern, o) for o in ws.train_offsets.values()]


def adapter_for(model: torch.nn.Module, **kw: object) -> ReservoirAdapter | GradientAdapter:
    """The natural adapter of a model (what ``adapt=True`` uses).

    A reservoir: ``ReservoirAdapter`` with ``readout="rls"``, its trained skill as the
    prior (``protect=trained_skill(model)``, so it does not forget) and ``reset_every=256``;
    pass ``readout="bpdc", protect=None`` for plain BPDC. Others: ``GradientAdapter``
    (Adam).

    Parameters
    ----------
    model : torch.nn.Module
        The model to adapt.
    **kw
        Override the adapter's settings.

    Returns
    -------
    ReservoirAdapter or GradientAdapter

    Raises
    ------
    ValueError
        ``model`` is None.
    """
    if model is None:
        raise ValueError("adapt=True needs a model (HybridIK(None, ...) has nothing to adapt)")
    from torchrc.models import ReservoirIK

    if isinstance(model, ReservoirIK):
        kw = {"readout": "rls", "reset_every": 256, **kw}
        if "protect" not in kw:
            kw["protect"] = trained_skill(model)
        return ReservoirAdapter(model, **kw)
    return GradientAdapter(model, **kw)


def runner_for(model: object) -> object:
    """An object running a model per sample with learning off, for ``HybridIK.step``.

    The reservoir's own step, a recurrent model's ``step``, otherwise its ``predict`` on the
    one sample.

    Parameters
    ----------
    model : object
        Any model of the protocol.

    Returns
    -------
    object
        With ``begin(u0)`` and ``forward_step(u_t)``.
    """
    if getattr(model, "reservoir", None) is not None:
        return ReservoirAdapter(model, bpdc_lr=None, ip_lr=None)
    if isinstance(model, torch.nn.Module) and hasattr(model, "step") and hasattr(model, "reset"):
        return GradientAdapter(model)
    return _FeedForward(model)
