"""The native fast path of a reservoir: its plan cache, the kernel step, the kernel sequence.

On CPU in float32/float64 (``Reservoir(native=True)``, the default; the flag plays the role of
torch.optim's ``foreach``/``fused``) the steps run in the native (numba) kernel of
``torchrc.reservoir.native`` instead of the PyTorch reference (``torchrc.reservoir.step``):
the fixed rows into the reservoir (98 % zeros) as CSR (``torchrc.reservoir.sparse``), the
adapted rows into the outputs dense, straight from ``weight``. Same equations; results equal the
PyTorch path to float rounding (``tests/test_batched.py``, float64). The PyTorch path is used off
CPU, with ``native=False`` or with ``TORCHRC_NATIVE=0``.
``torchrc.reservoir.fused.fused_epoch`` additionally runs whole training cycles (steps + BPDC
+ IP) in one kernel call. Measurements: ``docs/reservoir-performance.md``.

The kernel's ``Plan`` is built lazily (``PlanCache``) and
rebuilt when ``weight`` or ``mask`` is written in place by anything but BPDC (version counters)
or a tensor is replaced.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import torch

from torchrc.compat.torch import tensor_version
from torchrc.reservoir import native
from torchrc.reservoir.sparse import fixed_rows
from torchrc.reservoir.state import ReservoirState, StepTrace, row_major

if TYPE_CHECKING:
    from torchrc.reservoir.native import Plan, Result
    from torchrc.reservoir.network import Reservoir

__all__ = ["PLAN_TENSORS", "PlanCache", "kernel_step", "public_step", "record_kernel_step",
           "run_sequence"]

#: Tensors the compiled kernel points into (assigning one of them drops the plan).
PLAN_TENSORS = frozenset({"weight", "gain", "bias", "mask", "input_centre", "input_scale",
                          "out_bias"})


class PlanCache:
    """Cache of one reservoir's native-kernel ``Plan`` (never
    saved or copied).

    ``weight`` and ``mask`` are the tensors the plan was built from; ``key`` is
    ``(weight version, mask version, weight.requires_grad, native)`` at that time. BPDC's own
    in-place updates touch only rows ``:O`` of ``weight`` and move ``key`` along
    (``outputs_updated``); any other in-place write to ``weight`` or ``mask`` changes a
    version, so the plan (with its CSR of the fixed rows) is rebuilt. Replacing a tensor
    (``.to()``, ``load_state_dict``, attribute assignment) drops the cache (the module makes a new
    one).
    """

    __slots__ = ("key", "lane", "mask", "plan", "weight")

    def __init__(self) -> None:
        self.plan = self.key = self.weight = self.mask = self.lane = None

    def __deepcopy__(self, memo):  # the plan holds views of the tensors: a copy rebuilds its own
        return PlanCache()

    def __getstate__(self):
        return None

    def __reduce__(self):  # a pickled copy starts empty (None state would leave slots unset)
        return (PlanCache, ())

    def __setstate__(self, state) -> None:
        self.__init__()

    def get(self, res: Reservoir) -> Plan | None:
        """The plan for ``res``'s current tensors (rebuilt when they changed).

        Parameters
        ----------
        res : Reservoir
            The network.

        Returns
        -------
        Plan or None
            None (use PyTorch ops) with ``native=False``, off CPU, dtypes other than
            float32/64, or ``weight`` requiring grad.
        """
        w = self.weight
        if w is not None and self.key == (tensor_version(w), tensor_version(self.mask),
                                          w.requires_grad, res.native):  # fmt: skip
            return self.plan
        return self._build(res)

    def _build(self, res):
        w, mask = res.weight, res.mask
        self.plan = None
        lib = None
        if res.native and res.config.paper_form and w.device.type == "cpu" and not w.requires_grad:
            lib = native.load(w.dtype)
        parts = (w, res.gain, res.bias, res.input_centre, res.input_scale)
        if lib is not None and all(t.is_contiguous() for t in parts):
            O = res.n_outputs
            self.plan = native.Plan(
                lib,
                w,
                mask[:, :O].to(w.dtype).contiguous(),
                mask[:, :O].any(dim=1).to(w.dtype).contiguous(),
                fixed_rows(w[:, O:]),
                res.gain,
                res.bias,
                res.input_centre,
                res.input_scale,
                res.n_inputs,
            )
        self.weight, self.mask = w, mask
        self.key = (tensor_version(w), tensor_version(mask), w.requires_grad, res.native)
        return self.plan

    def lane_for(self, res: Reservoir, learn: tuple) -> Any:
        """The cached one-call route of ``res.step(u, target=d, learn=learn)``
        (``torchrc.reservoir.learn_lane.LearnLane``), made anew for other optimizers.

        Parameters
        ----------
        res : Reservoir
            The network.
        learn : tuple
            The optimizers.

        Returns
        -------
        LearnLane
            The route (it checks at every call whether it applies).
        """
        lane = self.lane
        if lane is None or not lane.serves(learn):
            from torchrc.reservoir.learn_lane import LearnLane  # it imports this module

            lane = self.lane = LearnLane(res, learn)
        return lane

    def outputs_updated(self, weight: torch.Tensor, version_before: int) -> None:
        """Note an in-place write of only rows ``:O`` of ``weight``: the CSR of the fixed rows
        is still valid.

        Parameters
        ----------
        weight : torch.Tensor
            The written ``weight``.
        version_before : int
            Its version counter before the write.
        """
        if self.key is not None and self.key[0] == version_before:
            self.key = (tensor_version(weight), *self.key[1:])


def kernel_step(st: ReservoirState, plan: Plan, u_enc: torch.Tensor,
                target: torch.Tensor | None, encode: bool, check: bool) -> torch.Tensor:
    """One kernel step of the state ``st`` (updated, trace recorded).

    Parameters
    ----------
    st : ReservoirState
        The state, updated.
    plan : Plan
        The kernel plan.
    u_enc : torch.Tensor
        ``(B, R)`` or ``(K, B, R)`` CPU inputs, encoded (raw with ``encode``).
    target : torch.Tensor or None
        ``(B, O)`` or ``(K, B, O)`` desired outputs (the error is recorded), or None.
    encode : bool
        Encode ``u_enc`` in the kernel.
    check : bool
        Check the input for NaN/inf.

    Returns
    -------
    torch.Tensor
        ``(K, B, O)``, ``x_O(k+1)``.

    Raises
    ------
    ValueError
        (State untouched.) ``check`` and NaN/inf in the input, or NaN/inf in the target.
    """
    prev = st.result
    d = None if target is None else target.detach().numpy()
    code, result = plan.step_np(
        u_enc.detach().numpy(), encode, check, None if prev else row_major(st.x_out),
        prev or row_major(st.y_res), d, torch.get_num_threads(),
    )  # fmt: skip
    if code:
        raise ValueError(f"{'u' if code == 1 else 'target'} contains NaN or inf")
    record_kernel_step(st, result)
    return result.out


def public_step(st: ReservoirState, plan: Plan, u: torch.Tensor, target: torch.Tensor | None,
                stacked: bool) -> torch.Tensor:
    """The public per-sample step (``Reservoir.step``) of one unbatched sample in the kernel.

    The caller checked type, dtype, device and shape; the NaN/inf checks run in the kernel.

    Parameters
    ----------
    st : ReservoirState
        The state, batch 1, updated.
    plan : Plan
        The kernel plan.
    u : torch.Tensor
        ``(R,)`` raw input, a CPU tensor of the plan's dtype.
    target : torch.Tensor or None
        ``(O,)`` desired output, or None.
    stacked : bool
        Return the stacked shape.

    Returns
    -------
    torch.Tensor
        ``x_O(k+1)`` in the public shape, ``(O,)`` or, stacked, ``(K, O)``.

    Raises
    ------
    ValueError
        (State untouched.) NaN/inf in ``u`` or the target.
    """
    prev = st.result
    if prev is not None and target is not None and plan.K == 1 and u.is_contiguous() \
            and target.is_contiguous():  # fmt: skip
        # the online kernel without updates: the same step, fewer conversions and arguments
        code, result = plan.learn_np(u.data_ptr(), target.data_ptr(), prev, *plan.no_learning)
    else:
        code, result = plan.step_np(
            u.numpy(), True, True, None if prev else row_major(st.x_out),
            prev or row_major(st.y_res), None if target is None else target.numpy(),
            torch.get_num_threads() if plan.K > 1 else 1,
        )  # fmt: skip
    if code:
        raise ValueError(f"{'u' if code == 1 else 'target'} contains NaN or inf")
    record_kernel_step(st, result)
    o = result.out_np
    return torch.from_numpy(o[:, 0] if stacked else o[0, 0])


def record_kernel_step(st: ReservoirState, result: Result) -> None:
    """Make the kernel step ``result`` the state of ``st`` and its last-step trace.

    Parameters
    ----------
    st : ReservoirState
        The state, updated.
    result : Result
        The kernel step's result.
    """
    st.index += 1
    st.trace = StepTrace(None, None, None, None, None, st.error_source(), st.index, result)
    st.set_kernel(result)


def run_sequence(st: ReservoirState, plan: Plan, u: torch.Tensor) -> torch.Tensor:
    """T steps of a batch-1 state in one kernel call.

    Leaves the same state and last-step trace as T single steps.

    Parameters
    ----------
    st : ReservoirState
        The batch-1 state, updated.
    plan : Plan
        The kernel plan.
    u : torch.Tensor
        ``(T, R)`` encoded inputs.

    Returns
    -------
    torch.Tensor
        ``(T, K, 1, O)`` outputs.
    """
    K, O = st.x_out.shape[0], st.x_out.shape[2]
    M = st.y_res.shape[2]
    T = u.shape[0]
    x_out = st.x_out.reshape(K, O).clone()
    x_res, y_res = st.x_res.reshape(K, M).clone(), st.y_res.reshape(K, M).clone()
    outs = x_out.new_empty(T, K, 1, O)
    unused = torch.zeros(K, 6, dtype=torch.float64)  # no learning: no hyper-parameters
    _, z_last = plan.cycle(
        u, None, x_out, x_res, y_res, x_out, unused, None, None, unused, (1.0, 1.0, 1.0),
        False, torch.get_num_threads(), outs,
    )  # fmt: skip
    st.x_out, st.x_res, st.y_res = x_out.view(K, 1, O), x_res.view(K, 1, M), y_res.view(K, 1, M)
    st.index += T
    err_prev = st.err if T == 1 else None
    st.err = None
    st.trace = StepTrace(z_last.view(K, 1, -1), st.x_out, st.x_res, st.y_res, None, err_prev,
                         st.index)  # fmt: skip
    return outs
