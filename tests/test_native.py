"""The native (numba) route equals the torch reference route: ONE table of cases (every task and
limit, batch sizes, dtypes, robots), in the style of torch's ``test_foreach_matches_forloop``.

numba is a core dependency: this module fails (never skips) where it is missing.
"""

import dataclasses

import numba  # noqa: F401 - the native route must exist in CI
import numpy as np
import pytest
import torch
from test_robot_robustness import arm_urdf  # tests/test_robot_robustness.py

import torchrc
from torchrc.data import training_pattern
from torchrc.hybrid import HybridIK

F64, F32 = torch.float64, torch.float32
_ROBOTS: dict = {}


def robot_of(name, dtype, tmp_path_factory):
    key = (name, dtype)
    if key not in _ROBOTS:
        if name == "mimic":       # a small tree with a mimic joint (k = -0.5, c = 0.1)
            path = arm_urdf(tmp_path_factory.mktemp("mimic"), name="mimic", extra_joint=(
                '<link name="l4"/><joint name="j4" type="revolute"><parent link="l2"/>'
                '<child link="l4"/><origin xyz="0.1 0 0"/><axis xyz="0 0 1"/>'
                '<limit lower="-2" upper="2" effort="1" velocity="1"/>'
                '<mimic joint="j2" multiplier="-0.5" offset="0.1"/></joint>'),
                j2_extra="")
            text = path.read_text().replace('<parent link="l2"/><child link="tip_l"/>',
                                '<parent link="l4"/><child link="tip_l"/>')
            path.write_text(text)
            rb = torchrc.load_robot(path, left_tip="tip_l", right_tip="tip_r", dtype=dtype)
        else:
            rb = torchrc.load_robot(name, dtype=dtype)
        _ROBOTS[key] = (rb, torchrc.WholeBodyController(rb),
                        torchrc.WholeBodyController(rb, backend="native"))
    return _ROBOTS[key]


def case(ctrl, B, kind, seed):
    """q (B, n), targets, offsets (B, 2, 3) that exercise the task or limit ``kind``."""
    rb = ctrl.robot
    g = torch.Generator().manual_seed(seed)
    dt = rb.dtype
    lo, hi = rb.lower, rb.upper
    randn = lambda *s: torch.randn(*s, dtype=F64, generator=g).to(dt)
    q = ctrl.default_posture + 0.3 * randn(B, rb.dof)
    d = 0.1 * randn(B, 2, 3)
    if kind == "on_limits":          # joints on their limits, pushed out: the locking pass
        edge = torch.rand(B, rb.dof, generator=g) < 0.4
        q = torch.where(edge, torch.where(torch.rand(B, rb.dof, generator=g) < 0.5, lo, hi), q)
    if kind == "in_margin":          # inside the avoidance margin: the limit term of z
        q = lo + 0.03 * (hi - lo) * torch.rand(B, rb.dof, generator=g).to(dt)
    q = q.clamp(lo, hi)
    x = rb.tool_tips(q, d)
    if kind == "posture":            # on target: only the null-space pull moves
        pass
    elif kind == "far":              # large errors: LM damping and the velocity limit
        x = x + 0.5 * randn(B, 2, 3)
    else:
        x = x + 0.05 * randn(B, 2, 3)
    return q, x, d


KINDS = ["tool_tips", "posture", "on_limits", "in_margin", "far"]
#: (robot, dtype, tolerance): asimo has a prismatic joint and a gaze joint, talos neither
ROUTES = [("asimo", F64, 1e-12), ("talos", F64, 1e-12), ("mimic", F64, 1e-12),
          ("asimo", F32, 2e-4)]


@pytest.mark.parametrize("robot_name,dtype,tol", ROUTES)
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("B", [1, 3, 17])
def test_native_matches_torch(robot_name, dtype, tol, kind, B, tmp_path_factory):
    rb, ref, nat = robot_of(robot_name, dtype, tmp_path_factory)
    q, x, d = case(ref, B, kind, seed=B * 31 + KINDS.index(kind))
    assert nat.uses_native(q, x, d) and not ref.uses_native(q, x, d)
    # the tree: tool tips, Jacobian (and the gaze joint's parent frame)
    e, J, Tw = rb.tree.tips_and_jacobian(q, d)
    extra = () if ref.gaze_task is None else (ref.gaze_task.parent,)
    e2, J2, *W = rb.tree.numpy_tips_and_jacobian(q.numpy(), d.numpy(), True, extra)
    assert e2.dtype == q.numpy().dtype
    assert np.abs(e.numpy() - e2).max() <= tol and np.abs(J.numpy() - J2).max() <= tol
    if extra:
        assert np.abs(Tw[extra[0]].numpy() - W[0][0]).max() <= tol
    # the tensor API (its native route for B <= FAST_BATCH, the torch route above)
    e3, J3 = rb.tool_tips_and_jacobian(q, d)
    assert e3.dtype == J3.dtype == dtype and e3.shape == e.shape and J3.shape == J.shape
    assert (e3 - e).abs().max() <= tol and (J3 - J).abs().max() <= tol
    assert (rb.tool_tips(q, d) - e).abs().max() <= tol
    # the controller step: every task and limit, with and without the velocity limit
    for limit_speed in (False, True):
        for alpha in (0.02, 0.25):
            a = ref.step(q, x, d, alpha, limit_speed=limit_speed)
            b = nat.step(q, x, d, alpha, limit_speed=limit_speed)
            for name, u, v in zip(("q", "error", "dq"), a, b):
                assert u.shape == v.shape and u.dtype == v.dtype, name
                assert (u - v).abs().max() <= tol, (name, limit_speed, (u - v).abs().max())
            assert rb.within_limits(b.q).all()
    # the refinement loop in one native call = the torch loop of the same steps
    # (a stopping tolerance below float32 resolution is only meaningful in float64)
    for steps, rtol in ((0, 1e-3), (4, 1e-3), (4, 1e-12 if dtype == F64 else 1e-5)):
        hy_t = HybridIK(None, rb, steps=steps, tol=rtol, controller=ref)
        hy_n = HybridIK(None, rb, steps=steps, tol=rtol, controller=nat)
        r_t, r_n = hy_t.refine(q, x, d), hy_n.refine(q, x, d)
        assert torch.equal(r_t.steps, r_n.steps)
        assert (r_t.q - r_n.q).abs().max() <= 100 * tol
        assert (r_t.residual - r_n.residual).abs().max() <= 100 * tol


def test_locking_pass_is_exercised(robot, monkeypatch):
    # the table's "on_limits" cases do run the torch route's locking pass
    ref = torchrc.WholeBodyController(robot)
    calls = []
    lock = type(ref.limits).lock
    monkeypatch.setattr(type(ref.limits), "lock", lambda self, *a: calls.append(1) or lock(self, *a))
    for B in (1, 3, 17):
        ref.step(*case(ref, B, "on_limits", seed=B * 31 + 2), 0.25, limit_speed=False)
    assert len(calls) >= 2


def test_native_route_reads_the_tasks_live(robot):
    # parameters changed after construction (in place or replaced) reach the native route
    ref = torchrc.WholeBodyController(robot)
    nat = torchrc.WholeBodyController(robot, backend="native")
    q, x, d = case(ref, 3, "far", seed=5)
    nat.step(q, x, d, 0.2)                 # the lane's address table is made before the changes
    for c in (ref, nat):
        c.tool_tips.damping, c.tool_tips.error_damping = 0.05, 2.0
        c.posture.default_posture = c.posture.default_posture + 0.1
        c.limits.margin.mul_(2.0)
        c.limits.gain = 1.5
        c.velocity.step_limit = c.velocity.step_limit * 0.5
    for limit_speed in (False, True):
        a = ref.step(q, x, d, 0.2, limit_speed=limit_speed)
        b = nat.step(q, x, d, 0.2, limit_speed=limit_speed)
        assert (a.q - b.q).abs().max() < 1e-12
    plain = torchrc.WholeBodyController(robot, backend="native").step(q, x, d, 0.2)
    assert (plain.q - b.q).abs().max() > 1e-6           # the changes did matter
    # after the cached table: a replaced settings object, and a task tensor of another dtype
    # (a copy) changed in place, are seen at the next call
    for c in (ref, nat):
        c.settings = dataclasses.replace(c.settings, nullspace_eps=1e-3)
    a, b = ref.step(q, x, d, 0.2), nat.step(q, x, d, 0.2)
    assert (a.q - b.q).abs().max() < 1e-12 and (b.q - plain.q).abs().max() > 1e-6
    for c in (ref, nat):
        c.limits.margin = c.limits.margin.float()
    nat.step(q, x, d, 0.2)
    for c in (ref, nat):
        c.limits.margin.mul_(0.25)
    a, b = ref.step(q, x, d, 0.2), nat.step(q, x, d, 0.2)
    assert (a.q - b.q).abs().max() < 1e-12


def test_a_copied_controller_reads_its_own_memory(robot):
    # the fast lane's address table and views point at one controller's memory: a deep copy
    # must read its own tasks, not the original's (changed or freed afterwards)
    import copy
    import gc

    nat = torchrc.WholeBodyController(robot, backend="native")
    q, x, d = case(nat, 1, "far", seed=7)
    want = nat.step(q, x, d, 0.2)          # the lane's table is made before the copy
    cp = copy.deepcopy(nat)
    with torch.no_grad():
        nat.posture.default_posture.add_(0.3)       # the original only
        nat.limits.margin.mul_(3.0)
    assert not torch.equal(nat.step(q, x, d, 0.2).q, want.q)    # the change matters
    del nat
    gc.collect()
    assert torch.equal(cp.step(q, x, d, 0.2).q, want.q)
    assert torch.equal(cp.step(q, x, d, 0.2).q, want.q)   # (its own kept outputs, not freed ones)
    with torch.no_grad():
        cp.posture.default_posture.add_(0.3)        # the copy's own tensors are read live
    assert not torch.equal(cp.step(q, x, d, 0.2).q, want.q)
    # pickled after the lanes ran (a Ray task, a checkpoint): the same numbers from its copy
    import pickle
    hy = torchrc.HybridIK(None, robot)
    hy.solve(x[0], d[0])
    twin = pickle.loads(pickle.dumps((cp, hy)))
    assert torch.equal(twin[0].step(q, x, d, 0.2).q, cp.step(q, x, d, 0.2).q)
    assert torch.equal(twin[1].solve(x[0], d[0]), hy.solve(x[0], d[0]))


def test_step_out_writes_the_callers_tensors():
    """``step(..., out=)``: the same numbers as the allocating call, bitwise, on the lane, in
    place (``out.q`` is ``q``) and off the lane (copied); versions bumped; bad ``out`` named."""
    rb, ref, nat = robot_of("asimo", F64, None)
    q, x, d = case(ref, 3, "on_limits", seed=12)
    for c in (nat, ref):
        for B in (1, 3):
            want = c.step(q[:B], x[:B], d[:B])
            out = torchrc.robot.Step(torch.empty(B, rb.dof, dtype=F64), torch.empty(B, dtype=F64),
                                     torch.empty(B, rb.dof, dtype=F64))
            v0 = [t._version for t in out]
            got = c.step(q[:B], x[:B], d[:B], out=out)
            assert got is out and all(torch.equal(u, v) for u, v in zip(want, got))
            assert all(t._version > v for t, v in zip(out, v0))
            lst = [torch.empty_like(t) for t in out]       # a list of three: a Step back
            got = c.step(q[:B], x[:B], d[:B], out=lst)
            assert type(got) is torchrc.robot.Step and got.q is lst[0]
            assert all(torch.equal(u, v) for u, v in zip(want, got))
            qi = q[:B].clone()                             # in place: q is out.q
            s = torchrc.robot.Step(qi, torch.empty(B, dtype=F64), torch.empty(B, rb.dof, dtype=F64))
            c.step(qi, x[:B], d[:B], out=s)
            assert all(torch.equal(u, v) for u, v in zip(want, s))
    # an input sharing memory with an output is read as it was before the step
    n = rb.dof
    for B in (1, 3):
        want = nat.step(q[:B], x[:B], d[:B])
        qb = torch.cat([q[:B].reshape(-1), torch.zeros(B, dtype=F64)])  # q's last entry = error's first
        q_in, err = qb[:B * n].view(B, n), qb[B * n - 1:B * n - 1 + B]
        xb = x[:B].clone()                                 # the error over the targets
        db = torch.zeros(B, n, dtype=F64)                  # dq over the offsets
        db.view(-1)[:6 * B] = d[:B].reshape(-1)
        cases = ((q_in, x[:B], d[:B], (torch.empty(B, n, dtype=F64), err, torch.empty(B, n, dtype=F64))),
                 (q[:B], xb, d[:B], (torch.empty(B, n, dtype=F64), xb.view(-1)[:B],
                                     torch.empty(B, n, dtype=F64))),
                 (q[:B], x[:B], db.view(-1)[:6 * B].view(B, 2, 3),
                  (torch.empty(B, n, dtype=F64), torch.empty(B, dtype=F64), db)))
        for qq, xx, dd, out in cases:
            got = nat.step(qq, xx, dd, out=out)
            assert all(torch.equal(u, v) for u, v in zip(want, got))
    # off the lane (strided out tensors): computed, then copied, the same numbers
    want = nat.step(q, x, d)
    wide = torch.empty(3, 2 * rb.dof, dtype=F64)
    out = (wide[:, ::2], torch.empty(3, dtype=F64), torch.empty(3, rb.dof, dtype=F64))
    assert nat.native.step_tensors(q, x, d, 0.25, True, 8, out) is None
    got = nat.step(q, x, d, out=out)
    assert all(torch.equal(u, v) for u, v in zip(want, got)) and got.q.data_ptr() == wide.data_ptr()
    # bad out: named
    e = torch.empty(3, dtype=F64)
    with pytest.raises(ValueError, match="out.q must be a torch.float64 tensor of shape"):
        nat.step(q, x, d, out=(torch.empty(2, rb.dof, dtype=F64), e, torch.empty_like(q)))
    with pytest.raises(ValueError, match="out.dq must be a torch.float64"):
        nat.step(q, x, d, out=(torch.empty_like(q), e, torch.empty_like(q, dtype=F32)))
    with pytest.raises(TypeError, match="out must be a Step or three tensors"):
        nat.step(q, x, d, out=torch.empty_like(q))
    with pytest.raises(TypeError, match="out.error must be a tensor"):
        nat.step(q, x, d, out=(torch.empty_like(q), None, torch.empty_like(q)))
    buf = torch.empty(2 * 3 * rb.dof + 3, dtype=F64)
    with pytest.raises(ValueError, match="out tensors overlap"):
        nat.step(q, x, d, out=(buf[:3 * rb.dof].view(3, rb.dof), buf[3 * rb.dof - 1:3 * rb.dof + 2],
                               buf[-3 * rb.dof:].view(3, rb.dof)))
    with pytest.raises(ValueError, match="targets contains NaN or inf"):
        nat.step(q, torch.full_like(x, float("nan")), d,
                 out=(torch.empty_like(q), torch.empty(3, dtype=F64), torch.empty_like(q)))


def _general(c, q, x, d):
    """The general native route's numbers (numpy in/out, nothing kept) for one step."""
    return [torch.from_numpy(a) for a in c.native(q.numpy(), x.numpy(), d.numpy(),
                                                   c.nullspace_step, True)]


@pytest.mark.parametrize("B", [1, 3, 9])
def test_kept_outputs_are_never_written_while_held(B):
    """The lane hands out a kept output buffer only when nothing references it: a result held
    in any form (the Step, one tensor, a view, a detach, ``.data``, a numpy array, its storage,
    a DLPack capsule, an autograd graph) keeps its values across many later calls, bitwise the
    general route's numbers of its own call; dropped results' buffers are reused (B <=
    RING_BATCH: q | error | dq in one kept storage)."""
    from torchrc.robot import native_step

    rb, ref, nat = robot_of("asimo", F64, None)
    c = torchrc.WholeBodyController(rb, backend="native")
    n = rb.dof
    q, x, d = case(ref, B, "on_limits", seed=40 + B)
    w = torch.ones(B, n, dtype=F64, requires_grad=True)

    def backward(g):
        w.grad = None
        g.backward()
        return w.grad

    def stored(s, k):      # a storage, and how to read field k from it later
        off, shape = s[k].storage_offset(), s[k].shape
        return s[k].untyped_storage(), k, lambda u: torch.empty(0, dtype=F64).set_(u, off, shape)

    holds = [  # (what is held, which field, how to read that field from it later)
        lambda s: (s, 0, lambda h: h.q), lambda s: (s.q, 0, lambda h: h),
        lambda s: (s.q[:, 1:], lambda want: want[0][:, 1:], lambda h: h),
        lambda s: (s.dq.detach(), 2, lambda h: h),
        lambda s: (s.q.data, 0, lambda h: h), lambda s: (s.q.numpy(), 0, torch.from_numpy),
        lambda s: stored(s, 1), lambda s: stored(s, 2),
        lambda s: (torch.utils.dlpack.to_dlpack(s.dq), 2, torch.utils.dlpack.from_dlpack),
        lambda s: ((w * s.q).sum(), 0, backward)]
    for form in holds:      # one form at a time, on a fresh controller (all its buffers free)
        c = torchrc.WholeBodyController(rb, backend="native")
        s = c.step(q, x, d)
        want = _general(c, q, x, d)
        assert all(torch.equal(u, v) for u, v in zip(s, want))
        assert all(t._version == 0 and not t.requires_grad and t._base is None for t in s)
        h, k, read = form(s)
        want = k(want) if callable(k) else want[k]
        del s
        ring_backed = 0
        for i in range(1, 4 * native_step.RING_SLOTS):
            qi = q + 0.01 * i
            s = c.step(qi, x, d)
            assert all(torch.equal(u, v) for u, v in zip(s, _general(c, qi, x, d)))
            ring_backed += s.error.data_ptr() == s.q.data_ptr() + 8 * B * n
            del s
        assert torch.equal(read(h), want)
        # dropped results' buffers were reused (B <= RING_BATCH), else all allocated
        assert ring_backed == (4 * native_step.RING_SLOTS - 1 if B <= native_step.RING_BATCH
                               else 0)


def test_kept_outputs_loop_and_dropped_changes():
    """``s = ctrl.step(s.q, x, d)``: the results alternate between kept buffers and equal the
    general route bitwise; a result whose metadata or storage was changed before it was
    dropped (transposed, ``.data`` swapped, a requires_grad flag, resized) changes no later
    result; inference mode still returns inference tensors; a held result is intact."""
    rb, ref, nat = robot_of("talos", F64, None)
    c = torchrc.WholeBodyController(rb, backend="native")
    q, x, d = case(ref, 1, "far", seed=3)
    s = c.step(q, x, d)
    first = s
    seen = set()
    qi = q
    for _ in range(20):
        want = _general(c, s.q, x, d)
        s = c.step(s.q, x, d)
        assert all(torch.equal(u, v) for u, v in zip(s, want))
        seen.add(s.q.data_ptr())
    assert len(seen) == 2                   # the loop alternates between two kept buffers
    assert all(torch.equal(u, v) for u, v in zip(first, _general(c, qi, x, d)))
    for change in (lambda t: t.t_(), lambda t: setattr(t, "data", t.view(torch.int64)),
                   lambda t: t.requires_grad_(True), lambda t: t.resize_(1),
                   lambda t: t.share_memory_(), lambda t: t.as_strided_((1, t.shape[1]), (0, 0))):
        for _ in range(4):
            r = c.step(q, x, d)
            change(r.q)
            change(r.dq)
            del r
            r = c.step(q + 0.01, x, d)
            assert r.q.shape == (1, rb.dof) and r.q.dtype is F64 and r.q.is_contiguous()
            assert not r.q.requires_grad and not r.dq.requires_grad
            assert all(torch.equal(u, v) for u, v in zip(r, _general(c, q + 0.01, x, d)))
    with torch.inference_mode():
        r = c.step(q, x, d)
        assert all(t.is_inference() for t in r)
    r = c.step(q, x, d)
    assert not any(t.is_inference() for t in r)
    r.q.add_(1.0)                            # a result is an ordinary tensor: in place works
    assert r.q._version == 1


def test_kept_outputs_across_threads():
    """Two threads stepping one controller: every result is the general route's numbers of
    its own call, and stays so while held (the kept buffers are taken by one call only)."""
    import threading

    rb, ref, nat = robot_of("asimo", F64, None)
    c = torchrc.WholeBodyController(rb, backend="native")
    q, x, d = case(ref, 1, "tool_tips", seed=8)
    bad = []

    def run(k):
        held = []
        for i in range(300):
            qi = q + 1e-3 * (i % 7) + 1e-2 * k
            s = c.step(qi, x, d)
            if i % 3 == 0:
                held.append((s, qi))
            if len(held) > 5:
                held.pop(0)
            for h, qh in held:
                if not torch.equal(h.q, _general(c, qh, x, d)[0]):
                    bad.append(i)

    ts = [threading.Thread(target=run, args=(k,)) for k in range(2)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert not bad


def test_track_and_solve_agree_across_backends(robot):
    ref = torchrc.WholeBodyController(robot)
    nat = torchrc.WholeBodyController(robot, backend="native")
    x = training_pattern().double()[::64]
    d = torchrc.data.TRAIN_OFFSETS["x-off"].double()
    assert (ref.track(x, d) - nat.track(x, d)).abs().max() < 1e-9
    assert (ref.solve(x[1], d) - nat.solve(x[1], d)).abs().max() < 1e-9
    # HybridIK(None).track: one chained native call = the per-sample torch loop
    a = HybridIK(None, robot, steps=5, controller=ref).track(x, d)
    b = HybridIK(None, robot, steps=5, controller=nat).track(x, d)
    assert (a - b).abs().max() < 1e-10


def test_backend_choice(robot):
    auto = torchrc.WholeBodyController(robot, backend="auto")
    q1 = auto.default_posture[None]
    x = training_pattern().double()[:1]
    d = torchrc.data.TRAIN_OFFSETS["default"].double()[None]
    assert auto.uses_native(q1, x, d)
    assert not auto.uses_native(q1.expand(9, -1), x.expand(9, 2, 3), d.expand(9, 2, 3))
    assert not auto.uses_native(q1.float(), x.float(), d.float())      # not the robot's dtype
    assert not auto.uses_native(q1.clone().requires_grad_(True), x, d)  # autograd: torch
    assert torchrc.WholeBodyController(robot, backend="numpy").backend == "native"  # old name
    with pytest.raises(ValueError, match="backend"):
        torchrc.WholeBodyController(robot, backend="cuda")
    assert "backend='auto'" in repr(auto)


@pytest.mark.parametrize("robot_name", ["asimo", "talos"])
def test_restarts_match_torch_and_reach_far_targets(robot_name, tmp_path_factory):
    # far targets (tool tips of random postures within the limits): the native loop with
    # restarts = the torch loop with the same rule, and it reaches queries the plain loop misses
    rb, ref, nat = robot_of(robot_name, F64, tmp_path_factory)
    g = torch.Generator().manual_seed(0)
    q = rb.lower + (rb.upper - rb.lower) * torch.rand(200, rb.dof, generator=g, dtype=F64)
    d = torchrc.data.TRAIN_OFFSETS["default"].double().expand(200, 2, 3).contiguous()
    x = rb.tool_tips(q, d)
    q0 = ref.default_posture.expand(200, -1)
    kw = dict(steps=100, tol=1e-4, restart_every=25, restarts=3)
    a = HybridIK(None, rb, controller=ref, **kw).refine(q0[:40], x[:40], d[:40])
    b = HybridIK(None, rb, controller=nat, **kw).refine(q0[:40], x[:40], d[:40])
    assert torch.equal(a.steps, b.steps)
    assert (a.q - b.q).abs().max() < 1e-9 and (a.residual - b.residual).abs().max() < 1e-9
    assert (b.steps > 25).any()                                   # restarts did run
    # the defaults (restart every 25 steps, 8 postures) with a budget of 200 steps
    full = HybridIK(None, rb, controller=nat, steps=200).refine(q0, x, d)
    plain = HybridIK(None, rb, controller=nat, steps=200, restarts=0).refine(q0, x, d)
    assert rb.within_limits(full.q).all() and (full.steps <= 200).all()
    ok = lambda r: int((r.residual.amax(-1) <= 1e-4).sum())
    assert ok(full) > ok(plain)        # measured: asimo 192 -> 198, talos 182 -> 194 of 200


@pytest.mark.parametrize("qs,ds", [((), ()), ((1,), (1,)), ((3,), ()), ((2, 2), (2, 2)),
                                   ((2, 2), ())])
def test_tensor_api_native_shapes(qs, ds):
    """Batch shapes of the tensor API's native route (q (..., n), offsets (..., 2, 3) or one
    pair for all) equal the torch route; NaN/inf named; non-contiguous inputs."""
    from torchrc.robot import kinematics

    rb = robot_of("asimo", F64, None)[0]
    g = torch.Generator().manual_seed(len(qs) + 7 * len(ds))
    q = rb.lower + (rb.upper - rb.lower) * torch.rand(*qs, rb.dof, generator=g, dtype=F64)
    d = 0.1 * torch.randn(*ds, 2, 3, generator=g, dtype=F64)
    assert q.numel() <= rb.dof * kinematics.FAST_BATCH
    e, J = rb.tool_tips_and_jacobian(q, d)
    qb = q.reshape(-1, rb.dof)
    db = d.expand(*qs, 2, 3).reshape(-1, 2, 3)
    e_t, J_t, _ = rb.tree.tips_and_jacobian(qb, db)
    assert e.shape == (*qs, 2, 3) and J.shape == (*qs, 6, rb.dof)
    assert (e.reshape(-1, 2, 3) - e_t).abs().max() <= 1e-12
    assert (J.reshape(-1, 6, rb.dof) - J_t).abs().max() <= 1e-12
    qt = torch.cat([q, q], -1)[..., ::2]                   # a strided view of other values
    e2, _ = rb.tool_tips_and_jacobian(qt, d)
    e2_t, _, _ = rb.tree.tips_and_jacobian(qt.reshape(-1, rb.dof).contiguous(), db)
    assert (e2.reshape(-1, 2, 3) - e2_t).abs().max() <= 1e-12
    for bad in (float("nan"), float("inf")):
        qn, dn = q.clone(), d.clone()
        qn.view(-1)[-1], dn.view(-1)[-1] = bad, bad
        with pytest.raises(ValueError, match="q contains NaN or inf"):
            rb.tool_tips_and_jacobian(qn, d)
        with pytest.raises(ValueError, match="offsets contains NaN or inf"):
            rb.tool_tips(q, dn)
        with pytest.raises(ValueError, match="q contains NaN or inf"):
            rb.tool_tips(qn, dn)


def test_step_fast_lane():
    """``WholeBodyController.step``'s fast lane (float64 CPU tensors straight into the kernel)
    equals the torch route for the "auto" backend at B <= FAST_BATCH and for strided inputs;
    NaN/inf named; what it does not take (grad, other shapes) goes the general way."""
    rb, ref, nat = robot_of("asimo", F64, None)
    auto = torchrc.WholeBodyController(rb, backend="auto")
    q, x, d = case(ref, 3, "on_limits", seed=11)
    assert nat.native.step_tensors(q, x, d, 0.25, True, 8) is not None      # the lane is taken
    for c in (auto, nat):
        for B in (1, 3):
            a, b = ref.step(q[:B], x[:B], d[:B]), c.step(q[:B], x[:B], d[:B])
            for u, v in zip(a, b):
                assert u.shape == v.shape and (u - v).abs().max() <= 1e-12
    # strided (not C-contiguous) inputs: the general native route, the same numbers
    qs = torch.cat([q, q], -1)[:, ::2]
    assert nat.native.step_tensors(qs, x, d, 0.25, True, 8) is None
    a, b = ref.step(qs, x, d, 0.25), nat.step(qs, x, d, 0.25)
    assert (a.q - b.q).abs().max() <= 1e-12 and (a.dq - b.dq).abs().max() <= 1e-12
    # NaN / inf: named, nothing returned
    for bad in (float("nan"), float("inf")):
        for k, name in enumerate(("q", "targets", "offsets")):
            args = [q.clone(), x.clone(), d.clone()]
            args[k].view(-1)[-1] = bad
            with pytest.raises(ValueError, match=f"{name} contains NaN or inf"):
                nat.step(*args)
    # wrong shapes: the documented error
    with pytest.raises(ValueError, match="step needs"):
        nat.step(q, x[:2], d)
    # a real view with the negative bit (conj of a complex tensor): not the lane, same numbers
    qneg = torch.complex(torch.zeros_like(q), -q).conj().imag
    assert qneg.is_neg() and nat.native.step_tensors(qneg, x, d, 0.25, True, 8) is None
    assert (nat.step(qneg, x, d).q - ref.step(q, x, d).q).abs().max() <= 1e-12
    # another device (meta: shapes only) or dtype: not the lane
    for args in ((q.to("meta"), x, d), (q, x.to("meta"), d), (q, x, d.float())):
        assert nat.native.step_tensors(*args, 0.25, True, 8) is None
    # the lane's inputs are the caller's memory: its outputs are new tensors
    out = nat.step(q, x, d)
    assert all(o.data_ptr() not in (q.data_ptr(), x.data_ptr(), d.data_ptr()) for o in out)
    # a tensor that requires grad is not taken by the lane; without grad mode it still runs
    # natively (through the general route), with the same numbers
    qg = q.clone().requires_grad_(True)
    assert nat.native.step_tensors(qg, x, d, 0.25, True, 8) is None
    assert not auto.uses_native(qg, x, d)
    with torch.no_grad():
        assert auto.uses_native(qg, x, d)
        assert (auto.step(qg, x, d).q - ref.step(q, x, d).q).abs().max() <= 1e-12
