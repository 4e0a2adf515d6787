"""The native (numba) route of the controller step and of the whole refinement loop.

The equations of ``torchrc.robot.WholeBodyController.step`` (module docstring of
``torchrc.robot.control``, one task per file in ``torchrc.robot.tasks``), per sample::

    err = x_d - F(q, d) (6);  λ² = λ₀² + c_e |err|²                     ToolTipTask
    z   = α m ((q_def - q) + κ p(q)),  p = max(lo + μ - q, 0) - max(q - (hi - μ), 0)
                                                                      PostureTask, JointLimits
    dq  = W⁻¹Jᵀ [(J W⁻¹Jᵀ + λ² I)⁻¹ err - (J W⁻¹Jᵀ + ε I)⁻¹ J z] + z
          second pass when a joint leaves [lo, hi]: it is locked onto its limit (its column
          dropped, its motion J·locked taken from err) and dq += locked     JointLimits.lock
    dq <- dq / max(1, max_j |dq_j| / (v_j dt))                          VelocityLimit (optional)
    q'  = clip(q + dq, lo, hi);  pan = atan2(v_y, v_x), v = Rᵀ (m - (p + R o)),
          rate-limited (optional) and clipped                             GazeTask

and ``refine_kernel``, the loop of ``torchrc.hybrid.HybridIK.refine`` in one call: per
query, start from the closest of K candidate postures (max-hand residual), then step until both
tool tips are within ``tol`` or ``steps`` steps are taken (per-query early stop);
``refine_one_kernel`` is that loop for the one query of ``HybridIK.solve`` / ``HybridIK.step``
(flat inputs, results into the caller's buffers). NaN/inf inputs are found inside the kernels
(a return code; ``ValueError`` naming the input), so the batch-1 wrappers
(``NativeStep.step_tensors``, ``NativeStep.refine_one``) do no numpy work of their own. One
step works in a scratch buffer allocated once per call (``scratch_size``); the pointer
lane's step in one kept per controller (``scratch_len``, by address in its table).

The step's parameters (``StepParams``) are read from the controller's task objects at every
call (``NativeStep.params``: numpy views of their tensors, refreshed when a tensor is
replaced), so the route cannot drift from the torch reference. The 6x6 systems are solved by LU
with partial pivoting, as ``torch.linalg.solve``. Equal to the torch route to float rounding
(``tests/test_native.py``).
"""

from __future__ import annotations

import math
import operator
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import torch

from torchrc.compat.torch import mark_written, storage_handle, storage_use_count
from torchrc.jit import address_intrinsic, njit, numba
from torchrc.robot.native import NativeTree, TreeArrays, fk, jacobian, tips
from torchrc.robot.tasks.base import Task

if TYPE_CHECKING:
    from torchrc.robot.control import WholeBodyController

__all__ = ["NativeStep", "StepParams", "TABLE", "ensure_pointers", "pair_addresses", "pair_at",
           "refine_kernel", "refine_one_kernel", "refine_one_ptr_kernel", "step_kernel",
           "step_out_kernel", "step_ptr_kernel", "table_views"]


class StepParams(NamedTuple):
    """The step's parameters as the kernels read them (arrays (n,) unless noted)."""

    mask: np.ndarray         # 1 for the joints of the tool-tip task
    winv: np.ndarray         # mask / weights
    q_def: np.ndarray        # default posture
    lo: np.ndarray
    hi: np.ndarray
    margin: np.ndarray       # μ = margin · (hi - lo)
    step_limit: np.ndarray   # v dt
    gaze_offset: np.ndarray  # (3,) the pan joint's origin in its parent frame
    lam0_sq: float
    c_e: float
    eps: float
    gain: float
    gaze: int                # gaze joint index, -1 without one
    gaze_node: int           # native tree node of the gaze joint's parent frame
    gaze_step: float


@njit
def solve6(A, b, x):
    """x = A⁻¹ b for A (6, 6) (overwritten) by LU with partial pivoting; b (6,) overwritten."""
    for k in range(6):
        p = k
        for i in range(k + 1, 6):
            if abs(A[i, k]) > abs(A[p, k]):
                p = i
        if p != k:
            for j in range(6):
                A[k, j], A[p, j] = A[p, j], A[k, j]
            b[k], b[p] = b[p], b[k]
        for i in range(k + 1, 6):
            f = A[i, k] / A[k, k]
            for j in range(k + 1, 6):
                A[i, j] -= f * A[k, j]
            b[i] -= f * b[k]
    for i in range(5, -1, -1):
        s = b[i]
        for j in range(i + 1, 6):
            s -= A[i, j] * x[j]
        x[i] = s / A[i, i]


@njit
def scratch_size(n):
    """Length of the float64 scratch ``step_core`` works in, for n joints."""
    return 10 * n + 2 * 36 + 6 * 6 + 3


@njit
def step_core(p, q, x, W, e, J, alpha, limit_speed, qo, ws):
    """One controller step for one sample: q (n,), targets x (2, 3), the kinematics at q (W, tips
    e (2, 3), J (6, n)) -> qo (n,) and dq (n,) = ``ws[2n:3n]``; returns |err| before the step.
    ``ws`` (``scratch_size(n)``,) is the scratch (no allocation per step)."""
    n = q.shape[0]
    winv, z, dq, locked = ws[0:n], ws[n:2 * n], ws[2 * n:3 * n], ws[3 * n:4 * n]
    JW = ws[4 * n:10 * n].reshape((6, n))
    o = 10 * n
    A0, A1 = ws[o:o + 36].reshape((6, 6)), ws[o + 36:o + 72].reshape((6, 6))
    o += 72
    err, r0, r1, y0, y1, w = (ws[o:o + 6], ws[o + 6:o + 12], ws[o + 12:o + 18],
                              ws[o + 18:o + 24], ws[o + 24:o + 30], ws[o + 30:o + 33])
    err2 = 0.0
    for h in range(2):
        for r in range(3):
            err[3 * h + r] = x[h, r] - e[h, r]
    for r in range(6):
        err2 += err[r] * err[r]
    lam = p.lam0_sq + p.c_e * err2
    for j in range(n):
        pen = max(p.lo[j] + p.margin[j] - q[j], 0.0) - max(q[j] - (p.hi[j] - p.margin[j]), 0.0)
        z[j] = (alpha * p.mask[j]) * ((p.q_def[j] - q[j]) + p.gain * pen)
        winv[j] = p.winv[j]
        locked[j] = 0.0
    have_locked = False
    for _ in range(2):   # a second pass only when a joint would leave its limits
        for r in range(6):
            for j in range(n):
                JW[r, j] = J[r, j] * winv[j]
        for r in range(6):
            for s in range(6):
                acc = 0.0
                for j in range(n):
                    acc += JW[r, j] * J[s, j]
                A0[r, s] = acc
                A1[r, s] = acc
            A0[r, r] += lam
            A1[r, r] += p.eps
            acc = 0.0
            for j in range(n):
                acc += J[r, j] * z[j]
            r1[r] = acc
            r0[r] = err[r]
        solve6(A0, r0, y0)
        solve6(A1, r1, y1)
        for j in range(n):
            acc = 0.0
            for r in range(6):
                acc += JW[r, j] * (y0[r] - y1[r])
            dq[j] = acc + z[j]
        if have_locked:
            for j in range(n):
                dq[j] += locked[j]
            break
        any_out = False
        for j in range(n):
            qn = q[j] + dq[j]
            if qn < p.lo[j] or qn > p.hi[j]:
                locked[j] = min(max(qn, p.lo[j]), p.hi[j]) - q[j]
                winv[j] = 0.0
                z[j] = 0.0
                any_out = True
        if not any_out:
            break
        for r in range(6):
            acc = 0.0
            for j in range(n):
                acc += J[r, j] * locked[j]
            err[r] -= acc
        have_locked = True
    if limit_speed:
        ratio = 0.0
        for j in range(n):
            ratio = max(ratio, abs(dq[j]) / p.step_limit[j])
        ratio = max(ratio, 1.0)
        for j in range(n):
            dq[j] = dq[j] / ratio
    for j in range(n):
        qo[j] = min(max(q[j] + dq[j], p.lo[j]), p.hi[j])
    g = p.gaze
    if g >= 0:
        T = W[p.gaze_node]
        go = p.gaze_offset
        for r in range(3):
            head = T[4 * r + 3] + (T[4 * r] * go[0] + T[4 * r + 1] * go[1] + T[4 * r + 2] * go[2])
            w[r] = 0.5 * (x[0, r] + x[1, r]) - head
        v0 = T[0] * w[0] + T[4] * w[1] + T[8] * w[2]
        v1 = T[1] * w[0] + T[5] * w[1] + T[9] * w[2]
        dpan = math.atan2(v1, v0) - q[g]
        if limit_speed:
            dpan = min(max(dpan, -p.gaze_step), p.gaze_step)
        qo[g] = min(max(q[g] + dpan, p.lo[g]), p.hi[g])
    for j in range(n):
        dq[j] = qo[j] - q[j]
    return math.sqrt(err2)


@njit
def step_kernel(t, p, q, x, d, alpha, limit_speed, q_out, err_out, dq_out):
    """The controller step on a batch: q (B, n), targets x, offsets d (B, 2, 3) -> q_out (B, n),
    err_out (B,) |err| before the step, dq_out (B, n) = q_out - q. Returns 0, or 1, 2, 3 when
    q, x, d hold NaN/inf (nothing computed). Allocates its scratch (``step_rows``)."""
    n = q.shape[1]
    return step_rows(t, p, q, x, d, alpha, limit_speed, q_out, err_out, dq_out,
                     np.empty((t.src.shape[0], 16)), np.empty((2, 3)), np.empty((6, n)),
                     np.empty(scratch_size(n)))


@njit
def step_rows(t, p, q, x, d, alpha, limit_speed, q_out, err_out, dq_out, W, e, J, ws):
    """``step_kernel`` in the caller's scratch: W (M, 16), e (2, 3), J (6, n), ws
    (``scratch_size(n)``,), all overwritten."""
    if not _finite(q):
        return 1
    if not _finite(x):
        return 2
    if not _finite(d):
        return 3
    B, n = q.shape
    for b in range(B):
        fk(t, q[b], W)
        tips(t, W, d[b], e)
        jacobian(t, W, e, J)
        err_out[b] = step_core(p, q[b], x[b], W, e, J, alpha, limit_speed, q_out[b], ws)
        dq_out[b] = ws[2 * n:3 * n]
    return 0


@njit
def _residual(t, q, x, d, W, e, res):
    """FK at q into W, e; res (2,) per-hand distance; returns max(res)."""
    fk(t, q, W)
    tips(t, W, d, e)
    for h in range(2):
        s = 0.0
        for r in range(3):
            s += (e[h, r] - x[h, r]) ** 2
        res[h] = math.sqrt(s)
    return max(res[0], res[1])


@njit
def _finite(a):
    for v in a.ravel():
        if not np.isfinite(v):
            return False
    return True


@njit
def refine_kernel(t, p, q0, x, d, steps, tol, alpha, limit_speed, chain, restarts,
                  restart_every, q_out, res_out, taken_out):
    """The refinement loop: q0 (B, K, n) candidate starts (clipped to the limits), targets x,
    offsets d (B, 2, 3) -> q_out (B, n), per-hand residual res_out (B, 2), steps taken (B,).

    Per query: start from the candidate with the smallest max-hand residual (``chain``: query
    b > 0 from the solution of query b - 1 instead, a warm-started trajectory), then step until
    both hands are within ``tol``, at most ``steps`` steps in all. With ``restart_every`` > 0 a
    query not within ``tol`` after that many steps restarts from the next of ``restarts``
    (R, n) (the last attempt gets the remaining budget); the best end posture of all attempts
    is returned. Returns 0, or 1, 2, 3 when q0, x, d hold NaN/inf (nothing computed)."""
    for code, a in ((1, q0), (2, x), (3, d)):
        if not _finite(a):
            return code
    B, K, n = q0.shape
    R = restarts.shape[0] if restart_every > 0 else 0
    W = np.empty((t.src.shape[0], 16))
    e, J = np.empty((2, 3)), np.empty((6, n))
    q, qn, res = np.empty(n), np.empty(n), np.empty(2)
    ws = np.empty(scratch_size(n))
    for b in range(B):
        best = np.inf
        for k in range(1 if chain and b > 0 else K):
            for j in range(n):
                qn[j] = min(max(q_out[b - 1, j] if chain and b > 0 else q0[b, k, j], p.lo[j]),
                            p.hi[j])
            r = _residual(t, qn, x[b], d[b], W, e, res)
            if r < best:          # strictly closer; ties keep the earlier candidate
                best = r
                q[:] = qn
        if K > 1:
            best = _residual(t, q, x[b], d[b], W, e, res)
        top = np.inf              # the best max-hand residual after an attempt
        taken = 0
        attempt = 0
        while True:
            limit = steps - taken
            if attempt < R:
                limit = min(limit, restart_every)
            k = 0
            while k < limit and best > tol:
                jacobian(t, W, e, J)
                step_core(p, q, x[b], W, e, J, alpha, limit_speed, qn, ws)
                q[:] = qn
                k += 1
                best = _residual(t, q, x[b], d[b], W, e, res)
            taken += k
            if best < top:
                top = best
                q_out[b] = q
                res_out[b] = res
            if top <= tol or taken >= steps or attempt >= R:
                break
            for j in range(n):
                q[j] = min(max(restarts[attempt, j], p.lo[j]), p.hi[j])
            best = _residual(t, q, x[b], d[b], W, e, res)
            attempt += 1
        taken_out[b] = taken
    return 0


@njit
def refine_one_kernel(t, p, q0, x, d, steps, tol, alpha, limit_speed, restarts, restart_every,
                      q_out, info):
    """``refine_kernel`` for ONE query: q0 (K * n,) candidate starts (flat), targets x, offsets
    d (2, 3) -> q_out (n,) and info (n + 3,) = [steps taken, residual (2,), q]. Returns
    ``refine_kernel``'s code."""
    n = q_out.shape[0]
    xb, db = np.empty((1, 2, 3)), np.empty((1, 2, 3))
    for h in range(2):
        for r in range(3):
            xb[0, h, r] = x[h, r]
            db[0, h, r] = d[h, r]
    q, res, taken = np.empty((1, n)), np.empty((1, 2)), np.empty(1, np.int64)
    rc = refine_kernel(t, p, q0.reshape((1, q0.shape[0] // n, n)), xb, db, steps, tol, alpha,
                       limit_speed, False, restarts, restart_every, q, res, taken)
    if rc == 0:
        info[0] = taken[0]
        info[1], info[2] = res[0, 0], res[0, 1]
        for j in range(n):
            q_out[j] = info[3 + j] = q[0, j]
    return rc


#: layout of the pointer lane's address table (``NativeStep.table``): int64 addresses of the
#: tree's arrays (``TreeArrays``) and of the step parameters' arrays (``StepParams``), then the
#: sizes M (tree nodes), N (moving nodes), n (joints), the address of the step's scratch
#: (``scratch_len(M, n)`` float64, ``step_ptr_kernel``), the address of the step's float64
#: scalars (``SCALARS``), the gaze joint's index (-1: none) and its parent frame's node
TABLE = ("src", "kc", "basis", "par", "axes", "rev", "pris", "colmap", "mask", "winv", "q_def",
         "lo", "hi", "margin", "step_limit", "gaze_offset", "M", "N", "n", "scratch", "scalars",
         "gaze", "gaze_node")
#: the float64 scalars at ``TABLE``'s "scalars" address, as the tasks hold them
SCALARS = ("damping", "error_damping", "nullspace_eps", "limit_gain", "gaze_step")
_N_TABLE, _N_SCALARS = len(TABLE), len(SCALARS)


def scratch_len(M: int, n: int) -> int:
    """Length of the pointer step's float64 scratch (``step_rows``' W, e, J, ws) for M tree
    nodes and n joints."""
    return 16 * M + 6 + 6 * n + (10 * n + 2 * 36 + 6 * 6 + 3)   # W, e, J, scratch_size(n)

# numba's carray and torchrc.jit.address_intrinsic for the pointer kernels: set by ensure_pointers()
# before their first compile (numba is imported only then)
_carray = _address = None


def ensure_pointers() -> None:
    """Make the pointer kernels' helpers (numba's ``carray``, ``torchrc.jit.address_intrinsic``)
    before their first compile (imports numba)."""
    global _carray, _address
    if _address is None:
        _carray, _address = numba().carray, address_intrinsic()


@njit
def pair_at(addr):
    """The (2, 3) float64 array at the address ``addr`` (C-contiguous memory the caller keeps
    alive), for pointer kernels elsewhere."""
    return _carray(_address(addr, np.float64(0.0)), (2, 3))


@njit
def table_views(tab, damping, error_damping, eps, gain, gaze, gaze_node, gaze_step):
    """The tree (``TreeArrays``) and the step parameters (``StepParams``) behind the address
    table ``tab`` (layout ``TABLE``); the scalars as the tasks hold them (λ₀ squared here)."""
    f0, i0 = np.float64(0.0), np.int64(0)
    M, N, n = tab[16], tab[17], tab[18]
    t = TreeArrays(_carray(_address(tab[0], i0), (M,)), _carray(_address(tab[1], f0), (M, 2)),
                   _carray(_address(tab[2], f0), (M, 4, 16)), _carray(_address(tab[3], i0), (M,)),
                   _carray(_address(tab[4], f0), (N, 3)), _carray(_address(tab[5], f0), (2, N)),
                   _carray(_address(tab[6], f0), (2, N)), _carray(_address(tab[7], f0), (N, n)))
    p = StepParams(_carray(_address(tab[8], f0), (n,)), _carray(_address(tab[9], f0), (n,)),
                   _carray(_address(tab[10], f0), (n,)), _carray(_address(tab[11], f0), (n,)),
                   _carray(_address(tab[12], f0), (n,)), _carray(_address(tab[13], f0), (n,)),
                   _carray(_address(tab[14], f0), (n,)), _carray(_address(tab[15], f0), (3,)),
                   damping ** 2, error_damping, eps, gain, gaze, gaze_node, gaze_step)
    return t, p


@njit
def table_at(tab):
    """``table_views`` of the address table at the address ``tab`` (layout ``TABLE``, its
    scalars at its "scalars" address): the tree and the step parameters."""
    tb = _carray(_address(tab, np.int64(0)), (_N_TABLE,))
    fs = _carray(_address(tb[20], np.float64(0.0)), (_N_SCALARS,))
    t, p = table_views(tb, fs[0], fs[1], fs[2], fs[3], tb[21], tb[22], fs[4])
    return tb, t, p


@njit
def step_ptr_kernel(tab, B, q, x, d, q_out, err_out, dq_out, alpha, limit_speed):
    """``step_kernel`` with everything given by address: the tree and parameters by the table
    at ``tab`` (``table_at``), q (B, n), targets x and offsets d (B, 2, 3) and the outputs
    q_out (B, n), err_out (B,), dq_out (B, n) by the int64 addresses of C-contiguous float64
    memory the caller keeps alive (the outputs not overlapping the inputs); works in the
    table's scratch. Returns ``step_kernel``'s code."""
    tb, t, p = table_at(tab)
    n, f0 = tb[18], np.float64(0.0)
    W, e, J, ws = _table_scratch(tb)
    return step_rows(t, p, _carray(_address(q, f0), (B, n)), _carray(_address(x, f0), (B, 2, 3)),
                     _carray(_address(d, f0), (B, 2, 3)), alpha, limit_speed,
                     _carray(_address(q_out, f0), (B, n)), _carray(_address(err_out, f0), (B,)),
                     _carray(_address(dq_out, f0), (B, n)), W, e, J, ws)


@njit
def _table_scratch(tb):
    """The step's scratch in the table's work area: W (M, 16), e (2, 3), J (6, n), ws."""
    M, n, w, f0 = tb[16], tb[18], tb[19], np.float64(0.0)
    e, J, ws = w + 128 * M, w + 128 * M + 48, w + 128 * M + 48 + 48 * n
    return (_carray(_address(w, f0), (M, 16)), _carray(_address(e, f0), (2, 3)),
            _carray(_address(J, f0), (6, n)), _carray(_address(ws, f0), (scratch_size(n),)))


@njit
def step_out_kernel(tab, B, q, x, d, q_out, err_out, dq_out, alpha, limit_speed):
    """``step_ptr_kernel`` into the caller's tensors ``out``, which may be inputs: an input
    whose memory overlaps an output is copied first (``q_out = q``: the step in place), the
    others are read in place; works in the table's scratch. Returns ``step_kernel``'s code,
    or 4 when the outputs overlap each other (nothing written)."""
    tb, t, p = table_at(tab)
    n, f0 = tb[18], np.float64(0.0)
    size = 8 * B * n
    if _overlap(q_out, size, err_out, 8 * B) or _overlap(q_out, size, dq_out, size) \
            or _overlap(err_out, 8 * B, dq_out, size):
        return 4
    qa = _carray(_address(q, f0), (B, n))
    xa, da = _carray(_address(x, f0), (B, 2, 3)), _carray(_address(d, f0), (B, 2, 3))
    if _hits_outputs(q, size, q_out, err_out, dq_out, B, n):
        qa = qa.copy()
    if _hits_outputs(x, 48 * B, q_out, err_out, dq_out, B, n):
        xa = xa.copy()
    if _hits_outputs(d, 48 * B, q_out, err_out, dq_out, B, n):
        da = da.copy()
    W, e, J, ws = _table_scratch(tb)
    return step_rows(t, p, qa, xa, da, alpha, limit_speed, _carray(_address(q_out, f0), (B, n)),
                     _carray(_address(err_out, f0), (B,)), _carray(_address(dq_out, f0), (B, n)),
                     W, e, J, ws)


@njit
def _hits_outputs(a, na, q_out, err_out, dq_out, B, n):
    """Whether the bytes [a, a + na) overlap one of the step's outputs."""
    return _overlap(a, na, q_out, 8 * B * n) or _overlap(a, na, err_out, 8 * B) \
        or _overlap(a, na, dq_out, 8 * B * n)


@njit
def _overlap(a, na, b, nb):
    """Whether the byte ranges [a, a + na) and [b, b + nb) overlap."""
    return a < b + nb and b < a + na



@njit
def refine_one_ptr_kernel(tab, damping, error_damping, eps, gain, gaze, gaze_node, gaze_step,
                          q0, x, d, steps, tol, alpha, limit_speed, restarts, restart_every,
                          q_out, info):
    """``refine_one_kernel`` with the tree and parameters by the table ``tab`` (as
    ``step_ptr_kernel``) and the targets x, offsets d (2, 3) by address (C-contiguous float64
    memory the caller keeps alive); q0, restarts, q_out, info arrays as there."""
    t, p = table_views(tab, damping, error_damping, eps, gain, gaze, gaze_node, gaze_step)
    return refine_one_kernel(t, p, q0, pair_at(x), pair_at(d), steps, tol, alpha, limit_speed,
                             restarts, restart_every, q_out, info)


def pair_addresses(x: torch.Tensor, d: torch.Tensor) -> tuple[int, int] | None:
    """The memory addresses of two (2, 3) float64 CPU tensors the pointer kernels may read
    (targets and offsets of one query), or None.

    Only tensor attributes are read (no numpy array is made), both tensors' in one expression:
    each must be a float64, C-contiguous CPU tensor of shape (2, 3) that does not require grad
    and has no negative bit.

    Parameters
    ----------
    x, d : torch.Tensor
        The tensors.

    Returns
    -------
    tuple of int or None
        ``(x.data_ptr(), d.data_ptr())``, or None if either does not qualify (or is not a
        tensor).
    """
    try:     # (``_plain`` of both, inlined; ``stride() == (3, 1)`` with 6 elements: a
        # C-contiguous (2, 3))
        if x.dtype is _T64 and d.dtype is _T64 and x.is_cpu and d.is_cpu \
                and not (x.requires_grad or d.requires_grad or x.is_neg() or d.is_neg()) \
                and x.stride() == _PAIR_STRIDE and d.stride() == _PAIR_STRIDE \
                and x.numel() == 6 and d.numel() == 6:
            return x.data_ptr(), d.data_ptr()
    except (AttributeError, TypeError, RuntimeError):  # not a plain strided tensor
        pass
    return None


def _plain(t: torch.Tensor) -> bool:
    """Whether the pointer kernels may use the tensor's memory: float64, CPU, no gradient, no
    negative bit, C-contiguous (attributes only; AttributeError for a non-tensor)."""
    return t.dtype is _T64 and t.is_cpu and not (t.requires_grad or t.is_neg()) \
        and t.is_contiguous()


class NativeStep:
    """The native route of a controller's step (and refinement loop).

    Parameters
    ----------
    ctrl : WholeBodyController
        Its tasks (``tool_tips``, ``posture``, ``limits``, ``velocity``, ``gaze_task``),
        ``task_mask``, ``inverse_weights`` and ``settings.nullspace_eps`` are read at every call
        (the pointer lanes: again after any attribute assignment on the controller or a task,
        ``Task.edits``; the tensors' memory is read live).
    """

    def __init__(self, ctrl: WholeBodyController) -> None:
        self.ctrl = ctrl
        g = ctrl.gaze_task
        self.tree = NativeTree(ctrl.robot.tree, () if g is None else (g.parent,))
        self._n = self.tree.n
        self._key: tuple = ()
        self._views: tuple = ()
        self._params: tuple | None = None
        self._table: np.ndarray | None = None
        self._seen = -1                 # Task.edits when the views were read (-1: read again)
        self._head: tuple | None = None    # table() while _seen == Task.edits
        self._entries: dict = {}
        self._step_entry = self._out_entry = self._one_entry = self._one_ptr_entry = None
        # the pointer step's scratch: one per controller (the kernels hold the GIL, so two
        # threads stepping one controller run one after the other, never in it at once)
        self._scratch = np.empty(scratch_len(self.tree.arrays.src.shape[0], self._n))
        self._scalars = np.zeros(len(SCALARS))     # the table's scalars (written by table())
        self._tab_at = 0                # the address of self._table (0: not made)
        self._rings: dict = {}          # batch size -> its output slots (``_ring``)
        self._last = 0                  # the slot the last call handed out

    def __getstate__(self) -> dict:
        """A copy's or pickle's state: without the views of the tasks' memory and the address
        table (they point at this controller's memory); a copy reads its own at its first call.

        Returns
        -------
        dict
            The attributes, the cached views, table and compiled entries dropped.
        """
        s = self.__dict__.copy()
        s.update(_key=(), _views=(), _params=None, _table=None, _seen=-1, _head=None,
                 _tab_at=0, _rings={}, _entries={}, _step_entry=None, _out_entry=None,
                 _one_entry=None, _one_ptr_entry=None)   # (compiled entries do not pickle)
        return s

    def _check(self) -> None:
        """Re-make the views (and drop the address table) when a task's tensor was replaced;
        nothing to do while no attribute was assigned since (``Task.edits``)."""
        if self._seen == Task.edits:
            return
        seen = Task.edits              # before reading: an assignment meanwhile reads again
        self._head = None
        c = self.ctrl
        g = c.gaze_task
        lim = c.limits
        ts = (c.task_mask, c.inverse_weights, c.posture.default_posture, lim.lower, lim.upper,
              lim.margin, c.velocity.step_limit, None if g is None else g.offset)
        if len(ts) != len(self._key) or not all(map(operator.is_, ts, self._key)):
            views = [_view(v, 3) for v in ts]
            self._views = tuple(v for v, _ in views)
            # copies (another dtype) cannot follow in-place changes: read them again next time
            self._key = ts if all(shared for _, shared in views) else ()
            self._params = self._table = None
            self._tab_at = 0
        self._seen = seen if self._key else -1

    def params(self) -> StepParams:
        """The step's parameters, read from the controller's tasks now.

        Numpy views of their CPU tensors (shared memory: in-place changes are seen; a replaced
        tensor is re-read; tensors of another dtype are copied at every call), the scalars read
        at every call.

        Returns
        -------
        StepParams
            What the kernels read.
        """
        self._check()
        c = self.ctrl
        lim, g = c.limits, c.gaze_task
        tt = c.tool_tips
        scalars = (float(tt.damping) ** 2, float(tt.error_damping),
                   float(c.settings.nullspace_eps), float(lim.gain),
                   -1 if g is None else int(g.index), self.tree.N + 2 if g is not None else 0,
                   0.0 if g is None else float(g.step_limit))
        p = self._params
        if p is None or p[1] != scalars:            # the same views and numbers: reuse
            p = self._params = (StepParams(*self._views, *scalars), scalars)
        return p[0]

    def table(self) -> tuple:
        """The pointer kernels' view of the step's parameters, read from the tasks.

        The address table (layout ``TABLE``) of the tree's arrays and of the same views as
        ``params`` (re-made when a task's tensor is replaced), and the scalars as the tasks
        hold them. Read again after any attribute assignment on the controller or a task
        (``Task.edits``); in between the tuple is reused (the views share the tensors' memory,
        so in-place changes are seen without it; tensors of another dtype are copied, and
        then read again at every call).

        Returns
        -------
        tuple
            ``(table (23,) int64, damping, error_damping, nullspace_eps, limit gain, gaze index
            (-1: none), gaze node, gaze step limit)``: the leading arguments of
            ``refine_one_ptr_kernel``. The step kernels read the same by the table's address
            (its scalars written into ``SCALARS``' array here).
        """
        head = self._head
        if head is not None and self._seen == Task.edits:
            return head
        self._check()
        tab = self._table
        if tab is None:
            tr = self.tree
            tab = self._table = np.array([a.ctypes.data for a in (*tr.arrays, *self._views)]
                                         + [tr.arrays.src.shape[0], tr.N, tr.n,
                                            self._scratch.ctypes.data,
                                            self._scalars.ctypes.data, -1, 0], np.int64)
            self._tab_at = tab.ctypes.data
        c = self.ctrl
        tt, g = c.tool_tips, c.gaze_task
        gz = (-1, 0, 0.0) if g is None else (int(g.index), self.tree.N + 2, float(g.step_limit))
        head = (tab, float(tt.damping), float(tt.error_damping), float(c.settings.nullspace_eps),
                float(c.limits.gain), *gz)
        self._scalars[:] = (*head[1:5], gz[2])     # the same numbers by address (SCALARS)
        tab[21], tab[22] = gz[0], gz[1]
        if self._seen >= 0:             # valid until the next assignment
            self._head = head
        return head

    def _pointer_entries(self) -> tuple:
        """``step_ptr_kernel``'s and ``step_out_kernel``'s entries, typed once from canonical
        types (later calls convert the same way)."""
        if self._step_entry is None:
            ensure_pointers()
            self._step_entry = step_ptr_kernel.entry(0, 1, 0, 0, 0, 0, 0, 0, 0.0, True)
            self._out_entry = step_out_kernel.entry(0, 1, 0, 0, 0, 0, 0, 0, 0.0, True)
        return self._step_entry, self._out_entry

    def out_entry(self) -> Callable:
        """The compiled ``step_out_kernel`` (the step into given memory, inputs that overlap
        an output copied first), called with plain ints and floats.

        Returns
        -------
        callable
            ``f(table_address, B, q, targets, offsets, q_out, err_out, dq_out, alpha,
            limit_speed) -> code``: the addresses of C-contiguous float64 memory the caller
            keeps alive; code 0, else as ``raise_for`` reads it (nothing written then).
        """
        return self._pointer_entries()[1]

    @staticmethod
    def raise_for(code: int) -> None:
        """Raise what a step kernel's return code means: ``ValueError`` naming the input with
        NaN or inf (1 q, 2 targets, 3 offsets), or the outputs overlapping (4); 0: nothing.

        Parameters
        ----------
        code : int
            A step kernel's return code.
        """
        _raise(code, _STEP_NAMES)

    def table_address(self) -> int:
        """The address of the table ``table`` makes (read from the tasks as there), as the
        step kernels (``step_ptr_kernel``, ``step_out_kernel``) take it.

        Returns
        -------
        int
            The int64 address of the table (layout ``TABLE``), valid while this object lives
            and no task tensor is replaced.
        """
        self.table()
        return self._tab_at

    def __call__(self, q: np.ndarray, targets: np.ndarray, offsets: np.ndarray, alpha: float,
                 limit_speed: bool = True) -> tuple:
        """q (B, n), targets, offsets (B, 2, 3) float64 -> (q_new (B, n), |err| before (B,),
        dq (B, n))."""
        if q.ndim != 2 or targets.ndim != 3 or offsets.ndim != 3:
            raise ValueError("step needs q (B, n), targets and offsets (B, 2, 3)")
        q = _c(q)
        qn, err, dq = np.empty_like(q), np.empty(q.shape[0]), np.empty_like(q)
        args = (self.tree.arrays, self.params(), q, _c(targets), _c(offsets), float(alpha),
                bool(limit_speed), qn, err, dq)
        _raise(self._entry(step_kernel, args)(*args), _STEP_NAMES)
        return qn, err, dq

    def step_tensors(self, q: torch.Tensor, targets: torch.Tensor, offsets: torch.Tensor,
                     alpha: float, limit_speed: bool, max_batch: int,
                     out: tuple | None = None) -> tuple | None:
        """The controller step's pointer lane for float64 CPU tensors, or None (the caller's
        route).

        The checks read tensor attributes only (dtype, device, gradient, negative bit,
        contiguity, shape); the tensors' memory goes to the compiled step by address
        (``Tensor.data_ptr``, no numpy array made), the tree and parameters by the address
        of the table (``table``). Without ``out`` the results are new tensor objects: for a
        batch up to ``RING_BATCH`` (outside inference mode) aliases of one of ``RING_SLOTS``
        kept output buffers that nothing references any more (``_ring``), else newly allocated;
        with ``out`` the kernel (``step_out_kernel``) writes into those tensors. NaN/inf are
        checked inside the kernel.

        Parameters
        ----------
        q : torch.Tensor, shape (B, n)
            Joint angles.
        targets, offsets : torch.Tensor, shape (B, 2, 3)
            Tool-tip targets and tool offsets.
        alpha : float
            Null-space step.
        limit_speed : bool
            Apply the velocity limit.
        max_batch : int
            Largest batch for this lane (larger batches: None).
        out : tuple of torch.Tensor, optional
            ``(q_new (B, n), error (B,), dq (B, n))`` to write into: float64 CPU tensors as
            the inputs, not overlapping each other; ``out[0]`` may be ``q`` (the step in
            place).

        Returns
        -------
        tuple of torch.Tensor or None
            ``(q_new (B, n), |err| before (B,), dq (B, n))``, float64 (``out`` itself when
            given); None when the lane does not apply (another dtype or device, a tensor that
            requires grad, other shapes, not C-contiguous, a larger batch).

        Raises
        ------
        ValueError
            q, targets or offsets hold NaN or inf (named), or the ``out`` tensors overlap.
        """
        x, d = targets, offsets
        try:     # (``_plain`` of each, inlined)
            if not (q.dtype is _T64 and x.dtype is _T64 and d.dtype is _T64 and q.is_cpu
                    and x.is_cpu and d.is_cpu and not (q.requires_grad or x.requires_grad
                                                       or d.requires_grad or q.is_neg()
                                                       or x.is_neg() or d.is_neg())
                    and q.is_contiguous() and x.is_contiguous() and d.is_contiguous()):
                return None
            B, n = q.shape
            if n != self._n or B > max_batch or x.shape != (B, 2, 3) or d.shape != (B, 2, 3):
                return None
            if out is not None:
                qo, eo, do = out
                if not ((qo is q or _plain(qo)) and _plain(eo) and _plain(do)
                        and qo.shape == q.shape and eo.shape == (B,) and do.shape == q.shape):
                    return None
        except (AttributeError, TypeError, ValueError, RuntimeError):  # not plain tensors
            return None
        if self._head is None or self._seen != Task.edits:
            self.table()
        fn = self._step_entry or self._pointer_entries()[0]
        if out is not None:
            rc = self._out_entry(self._tab_at, B, q.data_ptr(), x.data_ptr(), d.data_ptr(),
                                 qo.data_ptr(), eo.data_ptr(), do.data_ptr(), alpha, limit_speed)
            if rc:
                _raise(rc, _STEP_NAMES)
            mark_written((qo, eo, do))    # written in place, as torch's out= (autograd checks it)
            return out
        # a kept output buffer that nothing references (``_ring``), else newly allocated
        r = None
        if B <= RING_BATCH and not _INFERENCE():     # (aliases would not be inference tensors)
            ring = self._rings.get(B) or self._new_ring(B)
            for k in _ORDER[self._last]:
                ts, st, cd, free, refs = ring[k]
                if _USE_COUNT(cd) == free and _REFS(st) == refs:
                    r = (ts[0].data, ts[1].data, ts[2].data)
                    if _USE_COUNT(cd) == free + 3 and _REFS(st) == refs:
                        self._last = k
                    else:             # taken meanwhile (another thread, a callback)
                        r = None
                    break
        if r is None:
            r = (_FROM_NUMPY(np.empty((B, n))), _FROM_NUMPY(np.empty(B)),
                 _FROM_NUMPY(np.empty((B, n))))
            p, pe, pd = r[0].data_ptr(), r[1].data_ptr(), r[2].data_ptr()
        else:                         # one buffer: q | error | dq
            p = r[0].data_ptr()
            pe = p + 8 * B * n
            pd = pe + 8 * B
        rc = fn(self._tab_at, B, q.data_ptr(), x.data_ptr(), d.data_ptr(), p, pe, pd, alpha,
                limit_speed)
        if rc:
            _raise(rc, _STEP_NAMES)
        return r

    def _new_ring(self, B: int) -> tuple:
        """The kept output buffers of batch B (``_ring``), made at its first call."""
        ring = self._rings[B] = _ring(B, self._n)
        return ring

    def refine(self, q0: np.ndarray, targets: np.ndarray, offsets: np.ndarray, steps: int,
               tol: float, alpha: float, limit_speed: bool, chain: bool = False,
               restarts: np.ndarray | None = None, restart_every: int = 0) -> tuple:
        """The whole refinement loop in one native call (``refine_kernel``).

        Parameters
        ----------
        q0 : numpy.ndarray, shape (B, K, n)
            Candidate starts (each query starts from the one closest to its targets).
        targets, offsets : numpy.ndarray, shape (B, 2, 3)
            Tool-tip targets and offsets.
        steps : int
            Step budget per query (all attempts together).
        tol : float
            Stop a query once both tips are within ``tol`` m.
        alpha : float
            Null-space step.
        limit_speed : bool
            Apply the velocity limit per step.
        chain : bool, default False
            Query b starts from the solution of query b - 1 (``track`` without a model).
        restarts : numpy.ndarray, shape (R, n), optional
            Restart postures.
        restart_every : int, default 0
            Steps per attempt before a restart (0: never).

        Returns
        -------
        q : numpy.ndarray, shape (B, n)
        residual : numpy.ndarray, shape (B, 2)
            Per-hand distance (m).
        taken : numpy.ndarray, shape (B,)
            Steps taken, int64.

        Raises
        ------
        ValueError
            Wrong ranks; q0, targets or offsets with NaN or inf (named).
        """
        if q0.ndim != 3 or targets.ndim != 3 or offsets.ndim != 3:
            raise ValueError("refine needs q0 (B, K, n), targets and offsets (B, 2, 3)")
        B, n = q0.shape[0], q0.shape[2]
        q, res, taken = np.empty((B, n)), np.empty((B, 2)), np.empty(B, np.int64)
        restarts = _NO_RESTARTS if restarts is None else _c(restarts).reshape(-1, n)
        args = (self.tree.arrays, self.params(), _c(q0), _c(targets), _c(offsets), int(steps),
                float(tol), float(alpha), bool(limit_speed), bool(chain), restarts,
                int(restart_every), q, res, taken)
        rc = self._entry(refine_kernel, args)(*args)
        if rc:
            _raise(rc, _STEP_NAMES)
        return q, res, taken

    def refine_one(self, q0: np.ndarray, targets: np.ndarray, offsets: np.ndarray, steps: int,
                   tol: float, alpha: float, limit_speed: bool, restarts: np.ndarray,
                   restart_every: int, q: np.ndarray, info: np.ndarray) -> None:
        """``refine`` for one query, into the caller's buffers (``refine_one_kernel``).

        Parameters
        ----------
        q0 : numpy.ndarray, shape (K * n,)
            The K candidate starts, flat, C-contiguous float64.
        targets, offsets : numpy.ndarray, shape (2, 3)
            C-contiguous float64.
        steps, tol, alpha, limit_speed, restart_every
            As ``refine``.
        restarts : numpy.ndarray, shape (R, n)
            Restart postures, C-contiguous float64.
        q : numpy.ndarray, shape (n,)
            Receives the refined joint angles.
        info : numpy.ndarray, shape (n + 3,)
            Receives [steps taken, per-hand residual (2,), the refined q].

        Raises
        ------
        ValueError
            q0, targets or offsets with NaN or inf (named; nothing written).
        """
        fn = self._one_entry
        args = (self.tree.arrays, self.params(), q0, targets, offsets, steps, tol, alpha,
                limit_speed, restarts, restart_every, q, info)
        if fn is None:    # typed once from canonical types (later calls convert the same way)
            fn = self._one_entry = refine_one_kernel.entry(*args[:5], int(steps), float(tol),
                                                           float(alpha), bool(limit_speed),
                                                           restarts, int(restart_every), q, info)
        rc = fn(*args)
        if rc:
            _raise(rc, _STEP_NAMES)

    def refine_one_ptr(self, q0: np.ndarray, x: int, d: int, steps: int, tol: float,
                       alpha: float, limit_speed: bool, restarts: np.ndarray, restart_every: int,
                       q: np.ndarray, info: np.ndarray) -> None:
        """``refine_one`` with the targets and offsets by address (``refine_one_ptr_kernel``).

        Parameters
        ----------
        q0 : numpy.ndarray, shape (K * n,)
            The K candidate starts, flat, C-contiguous float64.
        x, d : int
            Addresses (``pair_addresses``) of the (2, 3) targets and offsets, C-contiguous float64
            memory kept alive by the caller for the call.
        steps, tol, alpha, limit_speed, restarts, restart_every, q, info
            As ``refine_one``.

        Raises
        ------
        ValueError
            q0, targets or offsets with NaN or inf (named; nothing written).
        """
        head = self.table()
        fn = self._one_ptr_entry
        if fn is None:    # typed once from canonical types (later calls convert the same way)
            ensure_pointers()
            fn = self._one_ptr_entry = refine_one_ptr_kernel.entry(
                head[0], *map(float, head[1:5]), int(head[5]), int(head[6]), float(head[7]),
                q0, int(x), int(d), int(steps), float(tol), float(alpha), bool(limit_speed),
                restarts, int(restart_every), q, info)
        rc = fn(*head, q0, x, d, steps, tol, alpha, limit_speed, restarts, restart_every, q, info)
        if rc:
            _raise(rc, _STEP_NAMES)

    def _entry(self, kernel, args):
        """The kernel's entry point for these argument types (all prepared here: float64
        C-contiguous arrays, Python scalars, the fixed named tuples), looked up once."""
        fn = self._entries.get(kernel)
        if fn is None:
            fn = self._entries[kernel] = kernel.entry(*args)
        return fn


#: output buffers kept per batch size, and the largest batch that keeps them
RING_SLOTS, RING_BATCH = 3, 8
_ORDER = tuple(tuple((k + 1 + i) % RING_SLOTS for i in range(RING_SLOTS))
               for k in range(RING_SLOTS))    # slots to try after slot k was handed out
_USE_COUNT = storage_use_count
_REFS = sys.getrefcount
_INFERENCE = torch.is_inference_mode_enabled


def _ring(B: int, n: int) -> tuple:
    """``RING_SLOTS`` kept output buffers for batch B, for ``NativeStep.step_tensors``.

    Each slot is ``(templates (q (B, n), error (B,), dq (B, n)) on one float64 storage, that
    storage's Python object, its C handle, its use count and the object's refcount by this
    slot alone)``. The templates are never handed out: a call takes the first free slot
    after the last one handed out and returns new tensor objects on it (``.data`` aliases:
    new version counters, no history, as a fresh allocation). A slot is free when its
    storage's use count and its storage object's refcount are those of the slot alone:
    every tensor a result was made into, a view, a ``detach``, a numpy array (it holds the
    tensor), a DLPack capsule or an autograd graph holding one of them counts in the first,
    whoever holds the storage (``untyped_storage()`` returns torch's one object per storage)
    in the second; so a held result's memory is never written again. The counts are checked
    again after the aliases are made: another thread or a callback taking the same slot
    meanwhile makes both calls see it taken (both allocate)."""
    slots = []
    for _ in range(RING_SLOTS):
        with torch.inference_mode(False):      # (numpy memory, as allocated results)
            buf = _FROM_NUMPY(np.empty(B * (2 * n + 1)))
            ts = (buf[:B * n].view(B, n).data, buf[B * n:B * (n + 1)].data,
                  buf[B * (n + 1):].view(B, n).data)
        del buf
        st, cd = storage_handle(ts[0])
        slot = (ts, st, cd, _USE_COUNT(cd))
        refs = _REFS(st)      # held by: the slot, st, the argument (as in step_tensors)
        slots.append((*slot, refs))
    return tuple(slots)


_NO_RESTARTS = np.zeros((0, 0))
_STEP_NAMES = ("q", "targets", "offsets")


def _raise(rc: int, names: tuple) -> None:
    """A kernel's return code 1, 2, ... -> ``ValueError`` naming the input with NaN or inf
    (``step_out_kernel``'s 4: the out tensors overlap)."""
    if rc == 4:
        raise ValueError("step's out tensors overlap each other")
    if rc:
        raise ValueError(f"{names[rc - 1]} contains NaN or inf")


_F64 = np.dtype(np.float64)
_T64 = torch.float64
_PAIR_STRIDE = (3, 1)
_DATA_PTR = torch.Tensor.data_ptr
_FROM_NUMPY = torch.from_numpy


def _c(a: np.ndarray) -> np.ndarray:
    if a.dtype is _F64 and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(a, np.float64)


def _view(t, size: int) -> tuple[np.ndarray, bool]:
    """(a float64 numpy view of a CPU tensor, True) or (a float64 copy, False); (zeros(size),
    True) for None."""
    if t is None:
        return np.zeros(size), True
    a = t.detach().numpy()
    if a.dtype == np.float64 and a.flags.c_contiguous:
        return a, True
    return np.ascontiguousarray(a, np.float64), False
