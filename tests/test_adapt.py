"""Feedback-error learning without forgetting: RLS with an old-skill prior, OWM projection."""

import copy

import pytest
import torch

import torchrc
from torchrc.data import RIGHT_CENTER, TRAIN_OFFSETS, circle, training_pattern
from torchrc.hybrid import HybridIK, ReservoirAdapter, SkillMoment, skill_moment
from torchrc.optim import OutputProjection, OutputRows, ReadoutRLS, owm_projectors, rls_update_


def _rand(*shape, seed=0):
    return torch.randn(*shape, generator=torch.Generator().manual_seed(seed), dtype=torch.float64)


def _mask(K, O, P, seed=0):
    m = torch.rand(K, O, P, generator=torch.Generator().manual_seed(seed)) < 0.5
    m[..., 0] = True
    return m


def test_output_rows_gather_and_scatter():
    mask = _mask(2, 3, 9)
    rows = OutputRows.from_mask(mask)
    v = _rand(2, 4, 9)
    m = _rand(2, 9, 9)
    g, gm = rows.gather(v), rows.gather_moment(m)
    w = torch.zeros(2, 3, 9, dtype=torch.float64)
    rows.scatter_add_(w, torch.ones(2, 3, rows.index.shape[-1], dtype=torch.float64))
    assert torch.equal(w, mask.double())                     # exactly the present connections
    for k in range(2):
        for i in range(3):
            j = mask[k, i].nonzero().flatten()
            n = len(j)
            assert torch.equal(g[k, :, i, :n], v[k][:, j]) and (g[k, :, i, n:] == 0).all()
            assert torch.equal(gm[k, i, :n, :n], m[k][j][:, j]) and (gm[k, i, n:] == 0).all()


def test_rls_update_is_the_regularised_least_squares_solution():
    # n sequential steps == argmin sum (w z - d)^2 + (w - w0)^T (beta n0 C + delta I) (w - w0)
    K, O, P, n, n0, beta, delta = 1, 3, 8, 30, 20, 0.7, 0.05
    mask = _mask(K, O, P, seed=1)
    rows = OutputRows.from_mask(mask)
    w0 = _rand(K, O, P, seed=2) * mask
    z_old = _rand(n0, P, seed=3)
    cov = (z_old.T @ z_old / n0)[None]
    a = beta * n0 * rows.gather_moment(cov) + delta * torch.eye(rows.index.shape[-1])
    p = torch.linalg.inv(a)
    z, d = _rand(n, K, 2, P, seed=4), _rand(n, K, 2, O, seed=5)   # a batch of 2 per step
    w = w0.clone()
    for t in range(n):
        e = torch.einsum("kop,kbp->kbo", w, z[t]) - d[t]
        rls_update_(w, p, z[t], e, rows)
    assert torch.equal(w != 0, w0 != 0)                      # absent connections stay zero
    for i in range(O):
        j = mask[0, i].nonzero().flatten()
        A = beta * n0 * cov[0][j][:, j] + delta * torch.eye(len(j), dtype=torch.float64)
        Z = z[:, 0].reshape(2 * n, P)[:, j]                    # all 2n samples
        r = d[:, 0, :, i].reshape(2 * n) - Z @ w0[0, i, j]
        dw = torch.linalg.solve(A + Z.T @ Z, Z.T @ r)
        assert torch.allclose(w[0, i, j], w0[0, i, j] + dw, atol=1e-9)


def test_owm_projection_keeps_protected_outputs():
    res = torchrc.Reservoir.paper(4, 3, 200, seed=0, dtype=torch.float64)
    P = res.weight.shape[-1]
    z_old = _rand(12, P, seed=6)              # 12 < units per row (~44): a null space
    prior = ((z_old.T @ z_old / 12)[None], 12)
    proj = OutputProjection(res, prior, alpha=1e-8)
    before = proj.snapshot()
    res.reset_state(1)
    res.step(_rand(4, seed=7), target=_rand(3, seed=8))
    torchrc.BPDC(res, lr=0.5).step()
    raw = res.weight[:, :3] - before
    proj.apply_(before)
    delta = res.weight[:, :3] - before
    mask = res.mask[0, :3]
    for i in range(3):                                       # hand computation of ΔW_i Π_i
        j = mask[i].nonzero().flatten()
        C = prior[0][0][j][:, j]
        Pi = 1e-8 * torch.linalg.inv(C + 1e-8 * torch.eye(len(j), dtype=torch.float64))
        assert torch.allclose(delta[0, i, j], raw[0, i, j] @ Pi, atol=1e-10)
        assert (delta[0, i][~mask[i]] == 0).all()
    assert delta.abs().max() > 1e-3 * raw.abs().max()        # it still learns ...
    assert (delta[0] @ z_old.T).abs().max() < 1e-6 * (raw[0] @ z_old.T).abs().max()  # ... not there
    with pytest.raises(ValueError, match="alpha"):
        owm_projectors(prior[0][:, None], 0.0)


def test_skill_moment_matches_predict():
    # the recorded z are the ones predict uses: n tr(W C W^T) == sum_t |q_t|^2 (no joint data)
    res = torchrc.Reservoir.paper(12, 15, 40, seed=1, dtype=torch.float64)
    x = circle(0.1, RIGHT_CENTER, 16)
    skills = [(x, TRAIN_OFFSETS["default"]), (x, TRAIN_OFFSETS["x-off"])]
    res.reset_state(2)
    state = res.x.clone()
    mom = skill_moment(res, skills)
    assert isinstance(mom, SkillMoment) and mom.count == 32
    assert torch.equal(res.x, state)                         # the running state is untouched
    w = res.weight[0, :15]
    lhs = mom.count * torch.einsum("ip,pq,iq->", w, mom.mean[0], w)
    rhs = sum(res.predict(*s).square().sum() for s in skills)
    assert torch.allclose(lhs, rhs, rtol=1e-9)
    with pytest.raises(ValueError, match="at least one"):
        skill_moment(res, [])


def test_bad_arguments():
    res = torchrc.Reservoir.paper(12, 15, 20, seed=0)
    model = torchrc.ReservoirIK(n_reservoir=20, seed=0)
    with pytest.raises(ValueError, match="readout"):
        ReservoirAdapter(model, readout="lms")
    with pytest.raises(ValueError, match="delta"):
        ReservoirAdapter(model, readout="rls", rls_delta=0.0)
    with pytest.raises(ValueError, match="prior_weight"):
        ReadoutRLS(res, prior_weight=-1.0)
    with pytest.raises(ValueError, match="shape"):
        ReadoutRLS(res, prior=(torch.zeros(1, 3, 3), 5))
    with pytest.raises(ValueError, match="count"):
        ReadoutRLS(res, prior=(torch.zeros(1, 47, 47), 0))
    with pytest.raises(ValueError, match="pair"):
        ReadoutRLS(res, prior=torch.zeros(1, 47, 47))
    with pytest.raises(RuntimeError, match="target"):
        res.reset_state(1)
        res.step(torch.zeros(12))
        ReadoutRLS(res).step()


@pytest.fixture(scope="module")
def trained():
    # a briefly trained reservoir (as tests/test_hybrid.py)
    from torchrc.data import training_set
    from torchrc.reservoir import make_learners, run_epoch, steps_per_epoch

    model = torchrc.ReservoirIK(n_reservoir=200, seed=0)
    ts = training_set()
    u, d = ts.u.float(), ts.d.float()
    net = model.reservoir
    net.set_input_encoding(centre=u.mean(0), scale=u.std(0).clamp_min(1e-6) / 0.1)
    bpdc, ip, sch = make_learners(net, 6 * steps_per_epoch(u.shape[0]), bpdc_lr=(0.25, 0.03))
    for _ in range(6):
        run_epoch(net, u, d, bpdc, ip, sch)
    return model


@pytest.mark.slow
def test_protected_rls_adapts_without_forgetting(trained):
    robot = torchrc.load_robot("asimo")
    ctrl = torchrc.WholeBodyController(robot)
    P = training_pattern()
    old = [(P, TRAIN_OFFSETS[k]) for k in ("default", "x-off")]
    x = circle(0.1, RIGHT_CENTER, 64)
    o = torch.tensor([[0.05, 0.0, 0.0], [0.16, 0.0, 0.0]])      # right tool 16 cm along x

    def err(m, x, o):
        return torchrc.tool_tip_error(robot, m.predict(x, o), x, o)

    out = {}
    for protect in (None, old):
        model = copy.deepcopy(trained)
        hy = HybridIK(model, robot, steps=3, tol=1e-4, controller=ctrl)
        learner = ReservoirAdapter(model, readout="rls", protect=protect)
        for _ in range(3):
            q = hy.track(x, o, adapt=True, learner=learner)
            assert hy.last_residual.max() < 1e-3 and robot.within_limits(q).all()
        out[protect is None] = err(model, x, o), [err(model, *s) for s in old]
    before_new, before_old = err(trained, x, o), [err(trained, *s) for s in old]
    (new_p, old_p), (_, old_u) = out[False], out[True]
    # measured: new case 1.49 -> 0.29 cm; old 0.85 0.90 -> 0.88 0.85 cm (unprotected: 1.69 1.27)
    assert new_p < 0.5 * before_new                          # it learns the new case ...
    assert max(a / b for a, b in zip(old_p, before_old)) < 1.2    # ... and keeps the old one
    assert max(a / b for a, b in zip(old_u, before_old)) > max(a / b for a, b in zip(old_p,
                                                                                      before_old))


def test_reset_every_resets_on_schedule(trained):
    # reset + settle (the predict protocol) at samples 0, 10, 20 of a 25-sample stream, and the
    # network continues across track calls otherwise
    robot = torchrc.load_robot("asimo")
    model = copy.deepcopy(trained)
    hy = HybridIK(model, robot, steps=1)
    learner = ReservoirAdapter(model, bpdc_lr=None, reset_every=10)
    calls = []
    begin = learner.begin
    learner.begin = lambda u0: calls.append(len(learner.history)) or begin(u0)
    x = circle(0.1, RIGHT_CENTER, 25)
    o = TRAIN_OFFSETS["default"]
    hy.track(x, o, adapt=True, learner=learner)
    assert calls == [0, 10, 20]
    hy.track(x[:6], o, adapt=True, learner=learner)        # 5 since the last reset, then 10
    assert calls == [0, 10, 20, 30]
    # after a reset the answer is predict's (the same protocol: reset, settle, one step)
    fresh = ReservoirAdapter(model, bpdc_lr=None, reset_every=1)
    q_ff = torch.stack([fresh.begin(u) or fresh.forward_step(u)[0] for u in
                        torchrc.data.inputs.as_inputs(x[:3], o, dtype=torch.float32)[:, None]])
    for t in range(3):
        torch.testing.assert_close(q_ff[t], model.predict(x[t:t + 1], o, clamp=False)[0])
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="reset_every"):
            ReservoirAdapter(model, reset_every=bad)


def test_adaptation_run_arguments(trained):
    from torchrc.eval.adaptation import adaptation_run

    robot = torchrc.load_robot("asimo")
    learner = ReservoirAdapter(copy.deepcopy(trained), bpdc_lr=None)
    with pytest.raises(ValueError, match="case must be one of"):
        adaptation_run(trained, robot, "circle99", learner)
    with pytest.raises(ValueError, match="revs must be"):
        adaptation_run(trained, robot, "circle20", learner, revs=0)
