"""One online-learning step in one native call: ``Reservoir.step(u, target=d, learn=(bpdc, ip))``.

``net.step(u, target=d, learn=(bpdc, ip))`` means exactly ``out = net.step(u, target=d);
bpdc.step(); ip.step()``. For one unbatched sample of the paper network on the native route
(``Reservoir.fused_plan``) with a plain ``torchrc.optim.BPDC`` and/or
``torchrc.optim.IntrinsicPlasticity`` of the same network (no step hooks), the step and the
updates run in ONE kernel call (``torchrc.reservoir.paper_kernel.online_kernel``, which calls
the same three kernels as the separate calls: the results are bitwise those of the three
calls). The optimizers' hyper-parameters are read from their ``param_groups`` at every call
(a scheduler's new ``lr`` applies to the next call) and their step counts advance through
``count_applied``, so their state afterwards is the one the three calls leave.

Why an argument and not a deferred update: ``bpdc.step()`` must leave the weights updated when
it returns (torch.optim semantics; anybody may read ``net.weight``, a state dict or the
optimizer's parameters next), so its work cannot wait for the next ``net.step``; and
``net.step`` alone cannot apply updates nobody asked for yet. ``learn=`` says both at once.

``LearnLane`` is the route for one ``learn`` tuple, cached by the reservoir's plan cache
(dropped with it: ``.to()``, ``load_state_dict``, replaced tensors).
"""

from __future__ import annotations

from sys import getrefcount
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from torchrc.compat.torch import has_step_hooks
from torchrc.optim.applied import count_steps
from torchrc.optim.bpdc import BPDC
from torchrc.optim.ip import IntrinsicPlasticity
from torchrc.reservoir import paper_kernel as pk
from torchrc.reservoir.native import Result

if TYPE_CHECKING:
    from collections.abc import Sequence

    from torchrc.reservoir.native import Plan
    from torchrc.reservoir.network import Reservoir

__all__ = ["LearnLane"]

class LearnLane:
    """The one-call route of ``Reservoir.step(u, target=d, learn=learn)`` (see the module
    docstring).

    Parameters
    ----------
    reservoir : Reservoir
        The network.
    learn : Sequence
        The optimizers, in the order they are stepped.
    """

    __slots__ = ("b_seen", "bpdc", "dtype", "entry", "f0", "feedback", "hyper", "i_seen", "ip",
                 "lanes", "learn", "n_d", "n_u", "ok", "out_like", "plan", "plans", "reservoir",
                 "ring", "sc", "stacked", "tab")

    def __init__(self, reservoir: Reservoir, learn: Sequence[Any]) -> None:
        self.reservoir, self.learn = reservoir, tuple(learn)
        self.bpdc = self.ip = None
        ok = 1 <= len(self.learn) <= 2
        for i, opt in enumerate(self.learn):  # exactly these classes: a subclass may change step
            if getattr(opt, "reservoir", None) is not reservoir:
                ok = False
            elif type(opt) is BPDC and i == 0:
                self.bpdc = opt
            elif type(opt) is IntrinsicPlasticity and self.ip is None:
                self.ip = opt
            else:
                ok = False
        #: whether the route can apply at all (else every call takes the per-call route)
        self.ok = ok and reservoir.config.paper_form
        K = reservoir.n_networks
        self.hyper = np.ones((K, 6))  # [BPDC lr scale, eps, IP lr scale, h, c, 1/mu]
        self.sc = np.zeros(8)         # [lr_b, lr_i, a_min, a_max, b_max, use_b, use_i, use_prev]
        self.sc[5] = self.bpdc is not None
        self.sc[6] = self.ip is not None
        #: per optimizer, the param_groups entries the hyper-parameters were read from
        self.b_seen = self.i_seen = ()
        self.dtype = reservoir.dtype
        self.n_u, self.n_d = reservoir.n_inputs, reservoir.n_outputs
        #: the plan cache that holds this lane (``torchrc.reservoir.fast.PlanCache``; set by
        #: ``Reservoir.learn_lane``)
        self.plans = reservoir.plan_cache
        #: the plan the kernel entry was made for (``_attach``)
        self.plan = self.entry = self.f0 = self.lanes = None
        self.feedback = self.stacked = False
        #: the step buffers: ``Result`` s in slots 0 and 1 (the lane's own, used in turn), slot 2
        #: a state this lane did not make (read once); ``tab`` their addresses (``pk.LANE``)
        self.ring: list[Result | None] = [None] * pk.LANE_SLOTS
        self.tab = np.zeros(3 * pk.LANE_SLOTS + len(pk.LANE), dtype=np.int64)
        #: the returned output's shape and dtype (each call returns a new ``empty_like`` of it)
        self.out_like = torch.empty(0, dtype=self.dtype)

    def serves(self, learn: Sequence[Any]) -> bool:
        """Whether this lane is the route of ``learn`` (the same optimizers in the same order).

        Parameters
        ----------
        learn : Sequence
            The ``learn`` argument of a call.

        Returns
        -------
        bool
            True for the same optimizer objects in the same order.
        """
        mine = self.learn
        if len(learn) != len(mine):
            return False
        for a, b in zip(learn, mine):
            if a is not b:
                return False
        return True

    def step(self, u: Any, target: Any) -> torch.Tensor | None:
        """The step and the updates in one kernel call, or None where that does not apply
        (nothing done then: the caller takes the per-call route).

        The state lives in two buffer sets used in turn; a set is written again only when
        nothing outside the reservoir's state and trace refers to it (no tensor, view or
        ``Result`` of it held elsewhere: checked by reference counts), else it is replaced by a
        new one. The returned tensor is always new memory.

        Parameters
        ----------
        u : Any
            The ``u`` of ``Reservoir.step``; the route takes an ``(R,)`` C-contiguous CPU
            tensor of the module's dtype without grad.
        target : Any
            The ``target``; the route takes an ``(O,)`` tensor likewise.

        Returns
        -------
        torch.Tensor or None
            ``x_O(k+1)``, ``(O,)`` or, stacked, ``(K, O)``; None: not applicable.

        Raises
        ------
        ValueError
            (State untouched.) NaN/inf in ``u`` or the target.
        FloatingPointError
            An update made its parameters non-finite (as that optimizer's ``step()`` raises).
        """
        if type(u) is not torch.Tensor or type(target) is not torch.Tensor or not self.ok:
            return None
        dt = self.dtype
        # ``stride() == (1,)``: one dimension, contiguous (``numel`` its length; a length-1
        # tensor of another stride goes the other route)
        if u.dtype is not dt or target.dtype is not dt or u.requires_grad or target.requires_grad \
                or not u.is_cpu or not target.is_cpu or u.stride() != (1,) \
                or target.stride() != (1,) or u.numel() != self.n_u \
                or target.numel() != self.n_d or u.is_neg() or target.is_neg():  # fmt: skip
            return None
        res = self.reservoir
        plan = self.plans.get(res)  # (``res.fused_plan()`` without its frame)
        if plan is not self.plan:
            if plan is None:
                return None
            self._attach(plan)
        st = res.state
        prev = st.result
        ring = self.ring
        if prev is ring[0]:
            src, dst = 0, 1
        elif prev is ring[1]:
            src, dst = 1, 0
        else:  # a state this lane did not make: read from slot 2
            if prev is None:  # a state of tensors (after a reset): batch 1 only
                if st.x_out is None or st.x_out.shape[1] != 1:
                    return None
                prev = plan.start(st.x_out, st.y_res, st.err)
            elif not self._readable(prev):
                return None
            self._point(2, prev)
            src, dst = 2, 0
        r = ring[dst]
        tr = st.trace
        if getrefcount(r) != 3 + (0 if tr is None else tr.refers_to(r)) \
                or getrefcount(r.arr) != 2 or getrefcount(r.out_np) != 2 \
                or getrefcount(r.err_np) != 2:  # fmt: skip
            self._renew(dst)  # somebody holds it (or a view, a tensor of it): new buffers
        del r
        bpdc, ip, learn = self.bpdc, self.ip, self.learn
        has_err = prev.err_np is not None
        lr_b = lr_i = 0.0  # (the rate of a rule not applied: unread)
        use_prev = False
        if bpdc is not None:
            groups = bpdc.param_groups
            g = groups[0]
            lr = g["lr"]
            seen = self.b_seen
            if len(groups) != 1 or not seen or g is not seen[0] or g["eps"] is not seen[1] \
                    or g["lr_scale"] is not seen[2] or g["params"] is not seen[3] \
                    or type(lr) is not float:  # fmt: skip
                if not self._read_bpdc():
                    return None
            lr_b = lr if type(lr) is float else float(lr)  # (a real number: native_terms)
            use_prev = has_err and self.feedback
        if ip is not None:
            groups = ip.param_groups
            g = groups[0]
            lr = g["lr"]
            seen = self.i_seen
            if len(groups) != 1 or not seen or g is not seen[0] or g["mu"] is not seen[1] \
                    or g["lr_scale"] is not seen[2] or g["params"] is not seen[3] \
                    or g["a_min"] is not seen[4] or g["a_max"] is not seen[5] \
                    or g["b_max"] is not seen[6] or type(lr) is not float:  # fmt: skip
                if not self._read_ip():
                    return None
            lr_i = lr if type(lr) is float else float(lr)
        if has_step_hooks(*learn):  # (a re-read above checked its own optimizer already)
            return None
        out = torch.empty_like(self.out_like)  # new memory per call: the same work every call
        code = self.entry(plan.table, self.tab, u.data_ptr(), target.data_ptr(), src, dst,
                          has_err, out.data_ptr(), lr_b, lr_i, use_prev, self.f0)  # fmt: skip
        if code == 1 or code == 2:
            raise ValueError(f"{'u' if code == 1 else 'target'} contains NaN or inf")
        tr = st.record_kernel(ring[dst])
        if code == 0:  # (3: BPDC's update not finite, IP not applied; 4: IP's not finite)
            count_steps(learn, tr)
            return out
        if bpdc is not None:
            bpdc.count_applied(tr, 1)
            if code == 3:
                bpdc.check_finite(f"update {bpdc.state[res.weight]['step']} "
                                  f"(reservoir step {tr.index})")
        if ip is not None:
            ip.count_applied(tr, 1)
            if code == 4:
                ip.check_finite(f"update {ip.state[res.gain]['step']} (reservoir step {tr.index})")
        return out

    def _attach(self, plan: Plan) -> None:
        """Make the kernel entry for ``plan`` and, the first time, the buffers."""
        res = self.reservoir
        self.plan = plan
        self.feedback, self.stacked = res.has_output_feedback, res.stacked
        self.out_like = torch.empty((plan.K, plan.O) if self.stacked else (plan.O,),
                                    dtype=self.dtype)  # fmt: skip
        if self.entry is None:
            dt = plan.w.dtype
            self.f0 = dt.type(0.0)
            self.lanes = np.zeros(32 // dt.itemsize, dtype=dt)
            t = 3 * pk.LANE_SLOTS
            self.tab[t: t + 3] = (self.hyper.ctypes.data, self.sc.ctypes.data,
                                  self.lanes.ctypes.data)  # fmt: skip
            self._renew(0)
            self._renew(1)
        self.entry = plan.lib.online_kernel_at.entry(plan.table, self.tab, 0, 0, 0, 1, True, 0,
                                                     0.0, 0.0, True, self.f0)  # fmt: skip

    def _renew(self, s: int) -> None:
        """New buffers in slot ``s`` (the old ones stay with whoever holds them)."""
        plan = self.plan
        dt, K, O = plan.w.dtype, plan.K, plan.O
        arr = np.empty((K, 1, plan.P + 2 * plan.M), dtype=dt)
        self._point(s, Result(arr, np.empty((K, 1, O), dtype=dt), np.empty((K, 1, O), dtype=dt),
                              plan.P, plan.M))  # fmt: skip

    def _point(self, s: int, r: Result) -> None:
        """Slot ``s`` is ``r``: its addresses into the table (an absent ``err`` as 0)."""
        self.ring[s] = r
        e = r.err_np
        self.tab[3 * s: 3 * s + 3] = (r.out_np.ctypes.data, r.arr.ctypes.data,
                                      0 if e is None else e.ctypes.data)  # fmt: skip

    def _readable(self, r: Result) -> bool:
        """Whether the kernel can read the state ``r`` by address (batch 1, this plan's dtype,
        C-contiguous)."""
        plan, dt = self.plan, self.plan.w.dtype
        K, O, W = plan.K, plan.O, plan.P + 2 * plan.M
        parts = [(r.out_np, (K, 1, O)), (r.arr, (K, 1, W))]
        if r.err_np is not None:
            parts.append((r.err_np, (K, 1, O)))
        return all(a.dtype == dt and a.shape == shape and a.flags.c_contiguous
                   for a, shape in parts)  # fmt: skip

    def _read_bpdc(self) -> bool:
        """Read BPDC's hyper-parameters into the kernel's table (``BPDC.native_terms``);
        False: its update must go through ``step()``."""
        terms = self.bpdc.native_terms()
        if terms is None:
            self.b_seen = ()
            return False
        g = self.bpdc.param_groups[0]
        self.hyper[:, 1], self.hyper[:, 0] = terms[1], terms[2]
        self.sc[0] = terms[0]
        self.b_seen = (g, g["eps"], g["lr_scale"], g["params"]) if type(g["lr"]) is float else ()
        return True

    def _read_ip(self) -> bool:
        """Read IP's hyper-parameters into the kernel's table (``native_terms``); False: its
        update must go through ``step()``."""
        terms = self.ip.native_terms()
        if terms is None:
            self.i_seen = ()
            return False
        g = self.ip.param_groups[0]
        self.hyper[:, 2:] = terms[1]
        self.sc[1] = terms[0]
        self.sc[2], self.sc[3], self.sc[4] = terms[2]
        self.i_seen = (g, g["mu"], g["lr_scale"], g["params"], g["a_min"], g["a_max"],
                       g["b_max"]) if type(g["lr"]) is float else ()  # fmt: skip
        return True
