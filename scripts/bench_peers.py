"""torchrc's whole-body IK against the solvers a roboticist would otherwise pick: pink and pinocchio.

Peers (optional: ``pip install 'torchrc[bench]'``, also in ``dev``):

* pink — pinocchio differential IK with a QP (daqp): a position-only ``FrameTask`` per tool tip,
  a ``PostureTask`` (cost 1e-3, towards torchrc's default posture) and a ``ConfigurationLimit``;
  one ``solve_ik`` + ``integrate_inplace`` (dt = 1) per iteration;
* pinocchio DLS — a plain damped-least-squares loop in Python on pinocchio's kinematics
  (λ² = 1e-4 + |err|², clipped to the limits), the 30-line solver one writes by hand.

Both use the same URDF with the same locked joints and tool frames (FK agreement is checked first,
<= 1e-6 m). Then, on each robot (the ASIMO-like robot and Talos):

(a) cold queries from the default posture: 200 in the workspace (the robot's training pattern) and
    200 far (the tool tips of uniform random postures within the limits), to 1 mm and 0.1 mm,
    at most 200 iterations: µs per query (interleaved rounds: min and median of the rounds'
    means), success rate, mean iterations;
(b) streaming tracking of the training pattern and the 2× pattern (radius doubled about the
    circle centres), warm-started, to 0.1 mm: µs per sample, max error, max joint jump;
(c) a batch of B = 1024 queries (the training pattern with the four training offsets' targets);
(d) the small pieces: tool tips + Jacobian at batch 1, one controller step (and the compiled
    step alone), HybridIK's fixed overhead (a query already solved: validation + one native
    call, and that native call alone), each model's guess;
(e) the learned guess alone: ``HybridIK(None)`` against ``HybridIK(model)`` on the cold
    in-workspace queries, many interleaved rounds of these calls only;
(f) with ``--settle 30,10,5,3``: the reservoir's cold guess per settling steps (the guess
    alone, and ``HybridIK(reservoir, guess_settle_steps=s).solve``: time, success, refinement
    steps) on the in-workspace and the far queries. ``--only settle`` runs (f) alone,
    ``--only pieces`` (d) alone, ``--only guess`` (e) alone.

    python scripts/bench_peers.py [--robots asimo,talos] [--rounds 3] [--out docs/peers.md]

Models for ``HybridIK(model)`` (``--models``, from ``KINDS``: the default reservoir and MLP
presets, and small MLPs made for the guess) are trained once and cached in ``runs/bench_peers/``. Times are of this machine under its load: compare the ratios.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
import warnings
from pathlib import Path

import numpy as np
import torch

import torchrc
from torchrc.data.workspace import placement

TOLS = (1e-3, 1e-4)
MAX_ITER = 200


# ---------------------------------------------------------------------------- the peers
class PinModel:
    """pinocchio's reduced model of the robot (inactive joints locked) with two tool frames at
    the tool tips for the offsets ``d`` (2, 3); q in torchrc's joint order."""

    def __init__(self, rb, d: np.ndarray) -> None:
        import pinocchio as pin

        self.pin = pin
        desc = rb.description
        full = pin.buildModelFromUrdf(str(desc.urdf))
        q_ref = pin.neutral(full)
        for jn, v in desc.locked.items():
            q_ref[full.joints[full.getJointId(jn)].idx_q] = v
        keep = set(rb.joint_names)
        lock = [j for j in range(1, full.njoints) if full.names[j] not in keep]
        model = pin.buildReducedModel(full, lock, q_ref)
        for h, tip in enumerate(desc.tips):
            f = model.frames[model.getFrameId(tip)]
            T = np.eye(4) if desc.tools is None else desc.tools[h].double().numpy().copy()
            T[:3, 3] += T[:3, :3] @ d[h]
            model.addFrame(pin.Frame(f"tool_{h}", f.parentJoint, f.placement * pin.SE3(T),
                                     pin.FrameType.OP_FRAME))
        self.model, self.data = model, model.createData()
        self.frames = [model.getFrameId(f"tool_{h}") for h in range(2)]
        idx = []
        for name in rb.joint_names:
            j = model.joints[model.getJointId(name)]
            assert j.nq == 1, f"{name}: only 1-dof joints are mapped"
            idx.append(j.idx_q)
        self.idx = np.array(idx)        # torchrc joint k -> pinocchio q index
        self.lo, self.hi = rb.lower.numpy(), rb.upper.numpy()

    def to_pin(self, q: np.ndarray) -> np.ndarray:
        qp = np.zeros(self.model.nq)
        qp[self.idx] = q
        return qp

    def tips(self, qp: np.ndarray) -> np.ndarray:
        pin = self.pin
        pin.framesForwardKinematics(self.model, self.data, qp)
        return np.stack([self.data.oMf[f].translation for f in self.frames])

    def tips_and_jacobian(self, qp: np.ndarray):
        pin = self.pin
        m, dd = self.model, self.data
        pin.computeJointJacobians(m, dd, qp)
        pin.updateFramePlacements(m, dd)
        e = np.stack([dd.oMf[f].translation for f in self.frames])
        J = np.vstack([pin.getFrameJacobian(m, dd, f, pin.LOCAL_WORLD_ALIGNED)[:3]
                       for f in self.frames])
        return e, J


def dls_solve(pm: PinModel, x: np.ndarray, qp: np.ndarray, tol: float, max_iter: int = MAX_ITER):
    """The plain pinocchio damped-least-squares loop: -> (q, iterations, max-hand error)."""
    lo, hi = pm.model.lowerPositionLimit, pm.model.upperPositionLimit
    target = x.reshape(6)
    for it in range(max_iter + 1):
        e, J = pm.tips_and_jacobian(qp)
        err = target - e.reshape(6)
        r = max(np.linalg.norm(err[:3]), np.linalg.norm(err[3:]))
        if r <= tol or it == max_iter:
            return qp, it, r
        lam = 1e-4 + err @ err
        qp = np.clip(qp + J.T @ np.linalg.solve(J @ J.T + lam * np.eye(6), err), lo, hi)


class Pink:
    """pink's differential IK (see the module docstring)."""

    def __init__(self, pm: PinModel, q_def: np.ndarray) -> None:
        import pink
        from pink.limits import ConfigurationLimit
        from pink.tasks import FrameTask, PostureTask

        self.pink, self.pm = pink, pm
        self.tasks = [FrameTask(f"tool_{h}", position_cost=1.0, orientation_cost=0.0)
                      for h in range(2)]
        self.posture = PostureTask(cost=1e-3)
        self.posture.set_target(pm.to_pin(q_def))
        self.limits = [ConfigurationLimit(pm.model)]

    def solve(self, x: np.ndarray, qp: np.ndarray, tol: float, max_iter: int = MAX_ITER):
        pink, pin = self.pink, self.pm.pin
        conf = pink.Configuration(self.pm.model, self.pm.data, qp.copy())
        for h, t in enumerate(self.tasks):
            t.set_target(pin.SE3(np.eye(3), x[h]))
        tasks = [*self.tasks, self.posture]
        for it in range(max_iter + 1):
            e = np.stack([conf.get_transform_frame_to_world(f"tool_{h}").translation
                          for h in range(2)])
            r = float(np.linalg.norm(x - e, axis=-1).max())
            if r <= tol or it == max_iter:
                return conf.q, it, r
            v = pink.solve_ik(conf, tasks, 1.0, solver="daqp", limits=self.limits)
            conf.integrate_inplace(v, 1.0)


# ---------------------------------------------------------------------------- models
#: model kind -> (config, epochs, extra overrides): the default presets and small MLPs made for
#: HybridIK's guess (the shipped ``mlp`` config with narrower hidden layers)
KINDS = {"reservoir": ("reservoir", 15, []), "mlp": ("mlp", 100, []),
         "mlp64": ("mlp", 100, ["--model.init_args.hidden", "[64, 64]"]),
         "mlp32": ("mlp", 100, ["--model.init_args.hidden", "[32, 32]"]),
         "mlp16": ("mlp", 100, ["--model.init_args.hidden", "[16, 16]"])}


def trained(kind: str, robot: str, cache: Path):
    """The ``kind`` model (``KINDS``) trained for ``robot`` (cached)."""
    path = cache / f"{robot}-{kind}.ckpt"
    if path.exists():
        return torchrc.load_model(path).eval()
    from torchrc.training import build

    config, epochs, extra = KINDS[kind]
    cli = build(config, ["--trainer.max_epochs", str(epochs), "--trainer.callbacks=[]",
                         "--model.init_args.robot", robot, "--data.init_args.robot", robot,
                         *extra],
                trainer_defaults={"logger": False, "enable_checkpointing": False,
                                  "enable_progress_bar": False, "callbacks": []})
    cli.trainer.fit(cli.model, cli.datamodule)
    cache.mkdir(parents=True, exist_ok=True)
    cli.trainer.save_checkpoint(path)
    return torchrc.load_model(path).eval()


# ---------------------------------------------------------------------------- measuring
def _rounds(solvers: dict, run, rounds: int) -> dict:
    """Interleaved rounds: ``run(fn)`` -> (seconds, extra) per solver per round; -> name ->
    (min s, median s, extra of the last round)."""
    times: dict = {k: [] for k in solvers}
    extra: dict = {}
    for fn in solvers.values():      # warm up (compiled code loaded, caches filled): untimed
        run(fn)
    for _ in range(rounds):
        for k, fn in solvers.items():
            t, extra[k] = run(fn)
            times[k].append(t)
    return {k: (min(v), statistics.median(v), extra[k]) for k, v in times.items()}


def cold_queries(rb, pm, pk, hybrids, ctrl, X, d, tol, rounds):
    """(a): per solver µs/query (min, median over rounds), success, mean iterations.

    Each solver is timed on its calls alone: the peers' loops return their iterations and
    errors with the answer; torchrc's calls are timed without reading ``last_steps`` /
    ``last_residual`` (a second, untimed pass over the same deterministic queries reads
    them), as a control loop that only needs q would run."""
    q_def = ctrl.default_posture.numpy()
    qp0 = pm.to_pin(q_def)
    dt = torch.as_tensor(d)
    Xl = list(torch.as_tensor(X).unbind(0))     # the queries as a caller holds them

    def peer(f):
        def run():
            it, ok = [], []
            t0 = time.perf_counter()
            for x in X:
                _, k, r = f(x, qp0.copy(), tol)
                it.append(k)
                ok.append(r <= tol)
            return time.perf_counter() - t0, (it, ok)
        return run

    def ours(hy):
        def run():
            t0 = time.perf_counter()
            for x in Xl:
                hy.solve(x, dt, steps=MAX_ITER)
            t = time.perf_counter() - t0
            it, ok = [], []
            for x in Xl:                      # untimed: the same queries, their statistics
                hy.solve(x, dt, steps=MAX_ITER)
                it.append(int(hy.last_steps))
                ok.append(float(hy.last_residual.max()) <= tol)
            return t, (it, ok)
        return run

    def controller():
        q, res = ctrl.solve(torch.as_tensor(X), dt, tol=tol, max_iter=MAX_ITER,
                            return_residual=True)
        ok = (res.amax(-1) <= tol).tolist()
        return [0] * len(ok), ok

    solvers = {"pink": peer(pk.solve), "pinocchio DLS loop (Python)": peer(
        lambda x, q, t: dls_solve(pm, x, q, t))}
    for name, hy in hybrids.items():
        hy.tol = tol
        solvers[name] = ours(hy)

    def run(fn):
        t, out = fn()
        return t / len(X), out

    res = _rounds(solvers, run, rounds)
    # the torch controller once (slow): batch solve, per query
    t0 = time.perf_counter()
    out = controller()
    res["WholeBodyController.solve (torch, batched)"] = ((time.perf_counter() - t0) / len(X),) * 2 + (out,)
    return res


def streaming(rb, pm, pk, streams, X, d, tol, rounds):
    """(b): warm-started tracking; -> name -> (min s, median s, (max error m, max jump rad,
    mean iterations per sample)). torchrc's cycles are timed as a control loop runs them (one
    ``step`` per sample, q kept); the errors come from the returned postures' forward
    kinematics afterwards, the steps per cycle from a second, untimed pass (the stream is
    deterministic)."""
    q_def = streams["HybridIK(None).step"].controller.default_posture.numpy()
    dt = torch.as_tensor(d)
    Xt = torch.as_tensor(X)
    Xl = list(Xt.unbind(0))

    def peer(f):
        def run():
            qp, qs, errs, its = pm.to_pin(q_def), [], [], []
            t0 = time.perf_counter()
            for x in X:
                qp, k, r = f(x, qp, tol)
                qs.append(qp[pm.idx].copy())
                errs.append(r)
                its.append(k)
            return time.perf_counter() - t0, qs, max(errs), its
        return run

    def ours(hy):
        def run():
            hy.reset()
            t0 = time.perf_counter()
            qs = [hy.step(x, dt, steps=MAX_ITER) for x in Xl]
            t = time.perf_counter() - t0
            q = torch.stack(qs)
            err = float(torch.linalg.vector_norm(rb.tool_tips(q, dt) - Xt, dim=-1).max())
            hy.reset()
            its = []
            for x in Xl:                      # untimed: the steps per cycle
                hy.step(x, dt, steps=MAX_ITER)
                its.append(int(hy.last_steps))
            return t, list(q.numpy()), err, its
        return run

    solvers = {"pink (warm start)": peer(pk.solve),
               "pinocchio DLS loop (warm start)": peer(lambda x, q, t: dls_solve(pm, x, q, t))}
    for name, hy in streams.items():
        hy.tol = tol
        solvers[name] = ours(hy)

    def run(fn):
        t, qs, err, its = fn()
        q = np.stack(qs)
        return t / len(X), (err, float(np.abs(np.diff(q, axis=0)).max()), float(np.mean(its)))

    return _rounds(solvers, run, rounds)


def pieces(rb, pm, ctrl, hy, d, rounds, models):
    """(d): µs of the small pieces at batch 1."""
    from torchrc.hybrid.guess import native_guess

    q = ctrl.default_posture
    qp = pm.to_pin(q.numpy())
    dt = torch.as_tensor(d)
    x = rb.tool_tips(q, dt)
    nat = torchrc.WholeBodyController(rb, backend="native")
    q1, x1, d1 = q[None], x[None], dt[None]
    x1s = x1 + 0.01             # a step that moves
    u = torch.cat([dt.reshape(1, 6), x.reshape(1, 6)], -1)
    x3, d3, q3 = x1.numpy(), d1.numpy(), q[None, None].numpy()
    rs = hy.restart_postures.numpy()

    def kernel_only():     # the one native call of a solve (no validation, no conversions)
        hy.native.refine(q3, x3, d3, 3, hy.tol, hy.alpha, False, False, rs, hy.restart_every)

    # the step kernel alone on prepared numpy arrays (the anchor of the tensor API's step)
    from torchrc.robot.native_step import step_kernel, step_ptr_kernel

    ns = nat.native
    qa, xa, da = q1.numpy().copy(), x1s.numpy().copy(), d1.numpy().copy()
    qo, eo, dqo = np.empty_like(qa), np.empty(1), np.empty_like(qa)
    args = (ns.tree.arrays, ns.params(), qa, xa, da, nat.nullspace_step, True, qo, eo, dqo)
    step_entry = step_kernel.entry(*args)
    nat.step(q1, x1s, d1)       # the pointer lane's entry, typed by its first call
    po = torch.empty(2 * rb.dof + 1, dtype=torch.float64)   # q | error | dq, as a kept buffer
    p0 = po.data_ptr()
    pargs = (ns.table_address(), 1, q1.data_ptr(), x1s.data_ptr(), d1.data_ptr(), p0, p0 + 8 * rb.dof,
             p0 + 8 * (rb.dof + 1), nat.nullspace_step, True)
    ptr_entry = step_ptr_kernel.entry(*pargs)
    held, nat_held = [], torchrc.WholeBodyController(rb, backend="native")

    def step_held():            # every result kept (a trajectory): the lane allocates
        held.append(nat_held.step(q1, x1s, d1))     # (its own controller: nat's buffers free)
        if len(held) > 64:
            held.clear()

    xn0, dn0 = x.numpy(), dt.numpy()
    qi = q1.clone()             # the in-place step's state (moves on with each call)
    si = nat.step(qi, x1s, d1)._replace(q=qi)
    loop = torchrc.robot.ControlLoop(nat, q1, d1)     # its own state (moves on with each call)
    fns = {
        "tool tips + Jacobian, torchrc robot.tool_tips_and_jacobian": lambda: rb.tool_tips_and_jacobian(q, dt),
        "tool tips + Jacobian, torchrc native tree (numpy in/out)": lambda: rb.tree.numpy_tips_and_jacobian(q1.numpy(), d1.numpy()),
        "tool tips + Jacobian, pinocchio from Python": lambda: pm.tips_and_jacobian(qp),
        "controller step, native (tensor API)": lambda: nat.step(q1, x1s, d1),
        "controller step, native, every result held (newly allocated outputs)": step_held,
        "controller step, native, out= in place (q = out.q, nothing allocated)": lambda: nat.step(qi, x1s, d1, out=si),
        "controller step, ControlLoop.step (state, offsets and outputs kept by the loop)": lambda: loop.step(x1s),
        "controller step, native through numpy views (the general native route)": lambda: ns(q1.numpy(), x1s.numpy(), d1.numpy(), nat.nullspace_step, True),
        "controller step, the compiled step alone (prepared numpy arrays; anchor)": lambda: step_entry(*args),
        "controller step, the compiled pointer step alone (table and tensors by address; anchor of the lane)": lambda: ptr_entry(*pargs),
        "controller step, torch": lambda: ctrl.step(q1, x1s, d1),
        "HybridIK(None).solve, already solved (fixed overhead)": lambda: hy.solve(x, dt, steps=3),
        "HybridIK(None).solve, already solved, numpy inputs (the numpy lane, no addresses)": lambda: hy.solve(xn0, dn0, steps=3),
        "the native refinement call alone, already solved (anchor of the overhead)": kernel_only,
    }
    for k, m in models.items():
        um = u.to(m.dtype)
        fns[f"{k} guess, torch predict_u"] = lambda m=m, um=um: m.predict_u(um)
        g = native_guess(m)
        if g is not None:
            xn, dn = x.numpy(), dt.numpy()
            fns[f"{k} guess, native forward alone"] = lambda g=g, xn=xn, dn=dn: g(xn, dn)
            hm = torchrc.HybridIK(m, rb)
            fns[f"HybridIK({k}).solve, same target (guess + its refinement, one native call)"] = \
                lambda hm=hm: hm.solve(x, dt, steps=3)

    def run(fn):
        n = 300
        with torch.no_grad():
            fn()
        t0 = time.perf_counter()
        with torch.no_grad():
            for _ in range(n):
                fn()
        return (time.perf_counter() - t0) / n, None

    return _rounds(fns, run, max(rounds, 7))


def _timed_solves(hy, Xl: list, dt, tol: float) -> tuple:
    """``hy.solve`` on every query, timed (no ``last_*`` read), then again untimed for the
    statistics; -> (s per query, mean refinement steps, success rate at ``tol``)."""
    t0 = time.perf_counter()
    for x in Xl:
        hy.solve(x, dt, steps=MAX_ITER)
    t = (time.perf_counter() - t0) / len(Xl)
    steps, ok = [], []
    for x in Xl:
        hy.solve(x, dt, steps=MAX_ITER)
        steps.append(int(hy.last_steps))
        ok.append(float(hy.last_residual.max()) <= tol)
    return t, float(np.mean(steps)), float(np.mean(ok))


def guess_rounds(hybrids: dict, X, d, tol: float, rounds: int) -> dict:
    """(e): does a learned guess pay? ``HybridIK(None).solve`` against ``HybridIK(model).solve``
    alone (no peers in between), on the cold in-workspace queries, in many interleaved rounds
    (these calls take µs, so the min of many rounds is what the machine's load leaves of them);
    -> name -> (min s, median s, mean refinement steps)."""
    dt = torch.as_tensor(d)
    Xl = list(torch.as_tensor(X).unbind(0))

    def ours(hy):
        def run():
            t, steps, _ = _timed_solves(hy, Xl, dt, tol)
            return t, steps
        return run

    for hy in hybrids.values():
        hy.tol = tol
    return _rounds({k: ours(hy) for k, hy in hybrids.items()}, lambda fn: fn(), rounds)


def settle_rounds(rb, model, sets: dict, d, tol: float, settles: list, rounds: int) -> dict:
    """(f): the reservoir's cold guess per settling steps s: the guess alone
    (``ReservoirGuess(model, s)``, one native settle + query) and
    ``HybridIK(model, guess_settle_steps=s).solve`` against ``HybridIK(None).solve`` on each
    set of cold queries, interleaved rounds; -> set label -> name -> (min s, median s,
    (success, mean refinement steps) or None)."""
    from torchrc.hybrid.reservoir_guess import ReservoirGuess

    dt = torch.as_tensor(d)
    out = {}
    for label, X in sets.items():
        Xl = list(torch.as_tensor(X).unbind(0))
        Xn = [x.numpy() for x in Xl]

        def ours(hy):
            def run():
                t, steps, ok = _timed_solves(hy, Xl, dt, tol)
                return t, (ok, steps)
            return run

        def guess(g):
            def run():
                t0 = time.perf_counter()
                for x in Xn:
                    g(x, d)
                return (time.perf_counter() - t0) / len(Xn), None
            return run

        solvers = {"HybridIK(None).solve": ours(torchrc.HybridIK(None, rb, tol=tol))}
        for st in settles:
            solvers[f"HybridIK(reservoir, guess_settle_steps={st}).solve"] = ours(
                torchrc.HybridIK(model, rb, tol=tol, guess_settle_steps=st))
            solvers[f"reservoir guess alone, {st} settling steps"] = guess(
                ReservoirGuess(model, st))
        out[label] = _rounds(solvers, lambda fn: fn(), rounds)
    return out


def settle_lines(res: dict, tol: float, own: int) -> list:
    """(f) as markdown tables."""
    lines = []
    for label, r in res.items():
        lines += [f"### (f) cold reservoir guess per settling steps (the model's own: {own}), "
                  f"{label}, to {tol * 1e3:g} mm", "",
                  "| solver | min / median µs per query | success | mean refinement steps |",
                  "|---|---:|---:|---:|"]
        for k, (tmin, tmed, st) in r.items():
            ok, steps = ("–", "–") if st is None else (f"{100 * st[0]:.1f} %", f"{st[1]:.2f}")
            lines.append(f"| {k} | {tmin * 1e6:.0f} / {tmed * 1e6:.0f} | {ok} | {steps} |")
        lines.append("")
    return lines


def batched(rb, pm, pk, hy, X, d, tol):
    """(c): B queries in one call (ours; the least of three calls, after a two-query call that
    compiles or loads the kernel) vs one call per query (peers), cold."""
    q_def = hy.controller.default_posture
    qp0 = pm.to_pin(q_def.numpy())
    B = X.shape[0]
    Xt = torch.as_tensor(X)
    dt = torch.as_tensor(d).expand(B, 2, 3).contiguous()
    out = {}
    hy.tol = tol
    hy.refine(q_def.expand(2, -1), Xt[:2], dt[:2], steps=MAX_ITER)   # not timed: compile/load
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        r = hy.refine(q_def.expand(B, -1), Xt, dt, steps=MAX_ITER)
        times.append(time.perf_counter() - t0)
    out["HybridIK(None).refine, one call"] = (min(times),
                                             float((r.residual.amax(-1) <= tol).float().mean()))
    for name, f in (("pink, per query", pk.solve),
                    ("pinocchio DLS loop, per query", lambda x, q, t: dls_solve(pm, x, q, t))):
        t0 = time.perf_counter()
        ok = [f(x, qp0.copy(), tol)[2] <= tol for x in X]
        out[name] = (time.perf_counter() - t0, float(np.mean(ok)))
    return out


# ---------------------------------------------------------------------------- main
def bench_robot(name: str, rounds: int, cache: Path, lines: list, queries: int = 200,
                kinds: tuple = ("reservoir", "mlp"), settles: tuple = (),
                only: str = "") -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rb = torchrc.load_robot(name)
    ws = placement(rb)
    d = np.asarray(ws.train_offsets[next(iter(ws.train_offsets))], dtype=np.float64)
    pm = PinModel(rb, d)
    ctrl = torchrc.WholeBodyController(rb)
    # FK agreement first
    g = torch.Generator().manual_seed(0)
    Q = rb.lower + (rb.upper - rb.lower) * torch.rand(200, rb.dof, generator=g, dtype=torch.float64)
    ours = rb.tool_tips(Q, torch.as_tensor(d)).numpy()
    theirs = np.stack([pm.tips(pm.to_pin(q)) for q in Q.numpy()])
    fk_err = float(np.abs(ours - theirs).max())
    lines += [f"## {name} ({rb.dof} joints)", "",
              f"Load average at the start: {' / '.join(f'{v:.2f}' for v in os.getloadavg())} "
              f"(1 / 5 / 15 min; {os.cpu_count()} cores)", "",
              f"FK agreement with pinocchio (200 random postures, same locked joints and tool "
              f"frames): max |Δ| = {fk_err:.2e} m", ""]
    assert fk_err <= 1e-6, f"{name}: FK disagrees with pinocchio by {fk_err} m"
    pattern = ws.training_pattern().double().numpy()
    step = max(1, len(pattern) // queries)
    sets = {"in the workspace (training pattern)": pattern[::step][:queries],
            "far (tool tips of random postures)": ours.reshape(200, 2, 3)[:queries]}
    if settles:          # (f) the reservoir's cold guess per settling steps
        m = trained("reservoir", name, cache)
        res = settle_rounds(rb, m, sets, d, 1e-4, list(settles), max(5 * rounds, 15))
        lines += settle_lines(res, 1e-4, m.reservoir.settle_steps)
        print("\n".join(lines[-(len(res) * (4 + 3 * len(settles) + 2)):]), flush=True)
    models = {k: trained(k, name, cache) for k in kinds}
    if only == "pieces":
        _pieces_lines(rb, pm, ctrl, d, rounds, models, lines)
    if only == "guess":
        hybrids = {"HybridIK(None).solve": torchrc.HybridIK(None, rb)}
        hybrids.update({f"HybridIK({k}).solve": torchrc.HybridIK(m, rb) for k, m in models.items()})
        _guess_lines(hybrids, sets["in the workspace (training pattern)"], d, rounds, lines)
    if only:
        lines += [f"Load average at the end: "
                  f"{' / '.join(f'{v:.2f}' for v in os.getloadavg())}", ""]
        print("\n".join(lines[-2:]), flush=True)
        return
    pk = Pink(pm, ctrl.default_posture.numpy())
    hybrids = {"HybridIK(None).solve": torchrc.HybridIK(None, rb)}
    for k, m in models.items():
        hybrids[f"HybridIK({k}).solve"] = torchrc.HybridIK(m, rb)
    for label, X in sets.items():
        for tol in TOLS:
            res = cold_queries(rb, pm, pk, hybrids, ctrl, X, d, tol, rounds)
            pink_t = res["pink"][0]
            lines += [f"### (a) cold queries {label}, to {tol * 1e3:g} mm", "",
                      "| solver | min / median µs per query | vs pink (min) | success | mean iterations |",
                      "|---|---:|---:|---:|---:|"]
            for k, (tmin, tmed, (it, ok)) in res.items():
                lines.append(f"| {k} | {tmin * 1e6:.0f} / {tmed * 1e6:.0f} | "
                             f"{pink_t / tmin:.2f}× | {100 * np.mean(ok):.1f} % | "
                             f"{np.mean(it):.1f} |")
            lines.append("")
            print("\n".join(lines[-len(res) - 4:]), flush=True)
    # (b) streaming
    c = pattern.mean(0, keepdims=True)
    streams = {"HybridIK(None).step": torchrc.HybridIK(None, rb)}
    for k, m in models.items():
        streams[f"HybridIK({k}).step"] = torchrc.HybridIK(m, rb)
    for label, X in (("training pattern", pattern), ("2× pattern", c + 2 * (pattern - c))):
        res = streaming(rb, pm, pk, streams, X, d, 1e-4, rounds)
        pink_t = res["pink (warm start)"][0]
        lines += [f"### (b) streaming, {label} ({len(X)} samples), to 0.1 mm", "",
                  "| solver | min / median µs per sample | vs pink (min) | max error mm | max joint jump rad | iterations per sample |",
                  "|---|---:|---:|---:|---:|---:|"]
        for k, (tmin, tmed, (err, jump, its)) in res.items():
            lines.append(f"| {k} | {tmin * 1e6:.0f} / {tmed * 1e6:.0f} | {pink_t / tmin:.1f}× | "
                         f"{err * 1e3:.3f} | {jump:.3f} | {its:.2f} |")
        lines.append("")
        print("\n".join(lines[-len(res) - 4:]), flush=True)
    # (c) batched
    X = np.concatenate([pattern] * 4)[:1024]
    res = batched(rb, pm, pk, torchrc.HybridIK(None, rb), X, d, 1e-4)
    lines += ["### (c) B = 1024 cold queries (training pattern ×4), to 0.1 mm", "",
              "| solver | ms for the batch | vs pink | success |", "|---|---:|---:|---:|"]
    pt = res["pink, per query"][0]
    for k, (t, ok) in res.items():
        lines.append(f"| {k} | {t * 1e3:.0f} | {pt / t:.1f}× | {100 * ok:.1f} % |")
    lines.append("")
    _pieces_lines(rb, pm, ctrl, d, rounds, models, lines)
    _guess_lines(hybrids, sets["in the workspace (training pattern)"], d, rounds, lines)
    lines += ["", f"Load average at the end: {' / '.join(f'{v:.2f}' for v in os.getloadavg())}",
              ""]
    print("\n".join(lines[-3:]), flush=True)


def _guess_lines(hybrids, X, d, rounds, lines) -> None:
    """(e) the learned guess alone, as a markdown table into lines."""
    res = guess_rounds(hybrids, X, d, 1e-4, max(5 * rounds, 15))
    lines += ["", f"### (e) the learned guess alone: cold in-workspace queries ({len(X)}), to "
              "0.1 mm, interleaved rounds of these solvers only", "",
              "| solver | min / median µs per query | vs HybridIK(None) (min) | mean refinement steps |",
              "|---|---:|---:|---:|"]
    t_none = res["HybridIK(None).solve"][0]
    for k, (tmin, tmed, steps) in res.items():
        lines.append(f"| {k} | {tmin * 1e6:.0f} / {tmed * 1e6:.0f} | {t_none / tmin:.2f}× | "
                     f"{steps:.2f} |")
    print("\n".join(lines[-len(res) - 5:]), flush=True)


def _pieces_lines(rb, pm, ctrl, d, rounds, models, lines) -> None:
    """(d) pieces, as a markdown table into lines."""
    res = pieces(rb, pm, ctrl, torchrc.HybridIK(None, rb), d, rounds, models)
    lines += ["### (d) small pieces at batch 1", "", "| piece | min / median µs |", "|---|---:|"]
    for k, (tmin, tmed, _) in res.items():
        lines.append(f"| {k} | {tmin * 1e6:.1f} / {tmed * 1e6:.1f} |")
    print("\n".join(lines[-len(res) - 4:]), flush=True)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robots", default="asimo,talos")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--cache", default="runs/bench_peers", help="trained models")
    ap.add_argument("--out", default=None, help="write the tables (markdown) here")
    ap.add_argument("--queries", type=int, default=200, help="cold queries per set")
    ap.add_argument("--models", default="reservoir,mlp", help=f"HybridIK(model) kinds, of {sorted(KINDS)} ('': none)")
    ap.add_argument("--settle", default="", help="(f): the reservoir's cold guess with these "
                    "settling steps, e.g. 30,10,5,3 ('': skip)")
    ap.add_argument("--only", default="", choices=("", "settle", "pieces", "guess"),
                    help="run (f) (with --settle), (d) or (e) only")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    lines: list = []
    for name in a.robots.split(","):
        bench_robot(name, a.rounds, Path(a.cache), lines, a.queries,
                    tuple(k for k in a.models.split(",") if k),
                    tuple(int(v) for v in a.settle.split(",") if v), a.only)
        if a.out:                        # after each robot: partial results survive
            Path(a.out).write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
