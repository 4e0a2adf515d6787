"""The streaming API (``HybridIK.reset`` / ``HybridIK.step``), the no-forgetting default of
``adapt=True``, and bad input to the refinement and the online learners."""

import copy

import pytest
import torch
from test_adapt import trained  # noqa: F401 - the briefly trained reservoir fixture

import torchrc
from torchrc.data import RIGHT_CENTER, TRAIN_OFFSETS, circle, training_pattern
from torchrc.hybrid import HybridIK, ReservoirAdapter
from torchrc.hybrid.adapt import HISTORY_SIZE, adapter_for, trained_skill


@pytest.fixture(scope="module")
def rb():
    return torchrc.load_robot("asimo")


def test_step_without_model_is_the_warm_started_track(rb):
    x = circle(0.12, RIGHT_CENTER, 12).double()
    o = TRAIN_OFFSETS["x-off"].double()
    hy = HybridIK(None, rb, steps=6)
    q_track = hy.track(x, o)
    hy.reset()
    q_step = torch.stack([hy.step(x[t], o) for t in range(12)])
    assert (q_track - q_step).abs().max() < 1e-12
    assert hy.last_residual.shape == (2,) and int(hy.last_steps) >= 0
    # torch route: the same stream
    ref = HybridIK(None, rb, steps=6, controller=torchrc.WholeBodyController(rb))
    assert (torch.stack([ref.step(x[t], o) for t in range(12)]) - q_step).abs().max() < 1e-10
    hy.reset()                                    # a new stream starts from the default posture
    first = hy.step(x[5], o, steps=0)
    assert torch.equal(first, hy.controller.default_posture)


def test_one_query_lane_results_are_the_callers(rb):
    """The one-call lane of ``solve`` / ``step``: the returned q is the caller's (changing it
    does not move the stream's next start), ``last_residual`` / ``last_steps`` are the
    refinement's, read late or early alike, and equal the torch route's."""
    x = circle(0.12, RIGHT_CENTER, 6).double()
    o = TRAIN_OFFSETS["default"].double()
    hy = HybridIK(None, rb, steps=6)
    ref = HybridIK(None, rb, steps=6, controller=torchrc.WholeBodyController(rb))
    for h in (hy, ref):
        h.reset()
    for t in range(6):
        q = hy.step(x[t], o)
        q_ref = ref.step(x[t], o)
        assert (q - q_ref).abs().max() < 1e-10
        if t % 2:                                    # read on odd cycles only
            assert torch.equal(hy.last_steps, ref.last_steps)
            assert hy.last_steps.dtype == torch.int64 and hy.last_steps.shape == ()
            r = hy.residual(q[None], x[t][None], o[None])[0]
            assert (hy.last_residual - r).abs().max() < 1e-12
        q.add_(0.3)                                  # the caller's tensor: the stream unchanged
    q = hy.solve(x[0], o)
    assert (hy.last_residual - hy.residual(q[None], x[0][None], o[None])[0]).abs().max() < 1e-12
    hy.last_residual = None                          # the setters still work
    assert hy.last_residual is None and hy.last_steps is not None


def test_pointer_lane_and_the_general_routes_agree(rb):
    """``solve`` / ``step`` take float64 CPU (2, 3) tensors by address; every other input
    (numpy, lists, strided, transposed, negative-bit or grad-requiring views, float32) goes through the
    numpy lane with the same answer; bad input gets the same named errors on both."""
    x = circle(0.12, RIGHT_CENTER, 4).double()
    o = TRAIN_OFFSETS["default"].double().contiguous()
    hy = HybridIK(None, rb, steps=6)
    wide = torch.stack([x, x], -1)                     # x[..., 0] below: a strided view

    def variants(t, v):
        yield v
        yield v.numpy()
        yield v.tolist()
        yield wide[t, ..., 0]
        yield torch.complex(torch.zeros_like(v), -v).conj().imag      # negative bit
        yield v.clone().requires_grad_(True)
        yield v.T.contiguous().T                                      # (2, 3), stride (1, 2)
        yield v.reshape(6)[None].reshape(2, 3)[:, :3]                 # a view, stride (3, 1)

    for t in range(4):
        ref = hy.solve(x[t], o)
        ref_steps = hy.last_steps
        for v in variants(t, x[t]):
            assert (hy.solve(v, o) - ref).abs().max() == 0.0
            assert torch.equal(hy.last_steps, ref_steps)
        assert (hy.solve(x[t].float(), o) - ref).abs().max() < 1e-6
    hy.reset()
    a = [hy.step(v, o) for v in x]
    hy.reset()
    b = [hy.step(v.numpy(), o.numpy()) for v in x]
    assert all(torch.equal(u, w) for u, w in zip(a, b))
    for bad in (float("nan"), float("inf")):
        for k, name in enumerate(("targets", "offsets")):
            for cast in (lambda v: v, lambda v: v.numpy()):
                args = [x[0].clone(), o.clone()]
                args[k][1, 2] = bad
                with pytest.raises(ValueError, match=f"{name} contains NaN or inf"):
                    hy.solve(*map(cast, args))
    with pytest.raises(ValueError, match=r"targets must have shape \(2, 3\)"):
        hy.solve(x[:2], o)


def test_step_starts_from_the_closer_of_guess_and_last_solution(rb, trained):  # noqa: F811
    model = copy.deepcopy(trained)
    twin = ReservoirAdapter(copy.deepcopy(trained), bpdc_lr=None)    # the same network, by hand
    hy = HybridIK(model, rb, steps=0)
    x = circle(0.1, RIGHT_CENTER, 6).double()
    o = TRAIN_OFFSETS["default"].double()
    hy.reset()
    prev = None
    for t in range(6):
        q = hy.step(x[t], o)[None]
        u = torch.cat([o.reshape(1, 6), x[t].reshape(1, 6)], -1).float()
        if t == 0:
            twin.begin(u)                 # the first cycle settles the network on its input
        q_ff = rb.clamp(twin.forward_step(u).double())
        cands = [q_ff] if prev is None else [q_ff, prev]
        res = [hy.residual(c, x[t][None], o[None]).amax() for c in cands]
        assert torch.allclose(q, cands[int(torch.stack(res).argmin())], rtol=0, atol=1e-12), t
        prev = q
    # and with refinement the cycle reaches the tolerance
    hy2 = HybridIK(copy.deepcopy(trained), rb, steps=8, tol=1e-4)
    for t in range(6):
        hy2.step(x[t], o)
        assert hy2.last_residual.max() <= 1e-4


@pytest.mark.slow
def test_adapt_true_does_not_forget_by_default(rb, trained):  # noqa: F811
    # the plain call: no learner given. It learns a new tool and keeps the training skill.
    P = training_pattern()
    old = [(P, TRAIN_OFFSETS[k]) for k in ("default", "x-off")]
    x = circle(0.1, RIGHT_CENTER, 64)
    o = torch.tensor([[0.05, 0.0, 0.0], [0.16, 0.0, 0.0]])       # right tool 16 cm along x

    def err(m, x, o):
        return torchrc.tool_tip_error(rb, m.predict(x, o), x, o)

    model = copy.deepcopy(trained)
    hy = HybridIK(model, rb, steps=3, tol=1e-4)
    for _ in range(3):
        hy.track(x, o, adapt=True)
    before_new, before_old = err(trained, x, o), [err(trained, *s) for s in old]
    assert err(model, x, o) < 0.5 * before_new
    assert max(err(model, *s) / b for s, b in zip(old, before_old)) < 1.2
    # the streaming call learns with the same default rule, kept in hybrid.learner
    hy2 = HybridIK(copy.deepcopy(trained), rb, steps=3)
    for t in range(4):
        hy2.step(x[t], o, adapt=True)
    assert hy2.learner.readout == "rls" and hy2.learner.rls.prior_weight > 0


def test_default_learner_protects_the_trained_skill(trained):  # noqa: F811
    learner = adapter_for(copy.deepcopy(trained))
    assert learner.readout == "rls" and learner.reset_every == 256
    plain = adapter_for(copy.deepcopy(trained), readout="bpdc", protect=None)
    assert plain.bpdc is not None and plain.projection is None     # plain BPDC stays an option
    # the skill: the model's own training inputs when it carries them (saved with checkpoints)
    model = copy.deepcopy(trained)
    skills = trained_skill(model)                    # none stored: the paper's training set
    assert len(skills) == 4 and skills[0][0].shape == (256, 2, 3)
    u = torchrc.data.inputs.as_inputs(training_pattern()[:8], TRAIN_OFFSETS["x-off"],
                                      dtype=torch.float64)
    model.skill_inputs = u
    ckpt: dict = {}
    model.on_save_checkpoint(ckpt)
    fresh = torchrc.ReservoirIK(n_reservoir=200, seed=0)
    fresh.on_load_checkpoint(ckpt)
    assert torch.equal(fresh.skill_inputs, u)
    (tx, to), = trained_skill(fresh)
    assert torch.equal(tx, training_pattern()[:8].double())


def test_refine_rejects_bad_starts_and_steps(rb):
    hy = HybridIK(None, rb)
    x = training_pattern().double()[:2]
    d = TRAIN_OFFSETS["default"].double().expand(2, 2, 3)
    q = hy.controller.default_posture.expand(2, -1).clone()
    bad = q.clone()
    bad[1, 3] = float("nan")
    for ctrl in (hy.controller, torchrc.WholeBodyController(rb)):
        h = HybridIK(None, rb, controller=ctrl)
        with pytest.raises(ValueError, match="q contains NaN"):
            h.refine(bad, x, d)
        with pytest.raises(ValueError, match="steps"):
            h.refine(q, x, d, steps=-5)
        # another float dtype is computed in the robot's
        r32, r64 = h.refine(q.float(), x.float(), d.float()), h.refine(q, x, d)
        assert r32.q.dtype == torch.float64 and (r32.q - r64.q).abs().max() < 1e-5
    with pytest.raises(ValueError, match="steps"):
        hy.solve(x[0], d[0], steps=-5)
    with pytest.raises(ValueError, match="targets contains NaN"):
        hy.solve(torch.full((2, 3), float("nan")), d[0])
    with pytest.raises(ValueError, match="shape"):
        hy.solve(x[0, 0], d[0])
    with pytest.raises(ValueError, match="steps"):
        hy.step(x[0], d[0], steps=-1)


def test_diverged_adaptation_rolls_back(rb, trained):  # noqa: F811
    model = copy.deepcopy(trained)
    net = model.reservoir
    hy = HybridIK(model, rb, steps=1)
    learner = ReservoirAdapter(model, bpdc_lr=1e30)
    x = circle(0.1, RIGHT_CENTER, 5)
    with pytest.raises(FloatingPointError):
        hy.track(x, TRAIN_OFFSETS["default"], adapt=True, learner=learner)
    assert torch.isfinite(net.weight).all() and torch.isfinite(net.gain).all()
    assert model.predict(x, TRAIN_OFFSETS["default"]).isfinite().all()


def test_history_is_bounded(rb, trained):  # noqa: F811
    model = copy.deepcopy(trained)
    assert ReservoirAdapter(model).history_size == HISTORY_SIZE
    learner = ReservoirAdapter(model, bpdc_lr=None, history_size=8)
    hy = HybridIK(model, rb, steps=1)
    x = circle(0.1, RIGHT_CENTER, 40)
    hy.track(x, TRAIN_OFFSETS["default"], adapt=True, learner=learner)
    assert 8 <= len(learner.history) <= 9
    with pytest.raises(ValueError, match="history_size"):
        ReservoirAdapter(model, history_size=0)
