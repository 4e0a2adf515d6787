"""HybridIK: the learned guess plus the controller's own feedback step (issue 12)."""

import math

import pytest
import torch

import torchrc
from torchrc.data import RIGHT_CENTER, TRAIN_OFFSETS, circle
from torchrc.hybrid import HybridIK


@pytest.fixture(scope="module")
def robot():
    return torchrc.load_robot("asimo")


@pytest.fixture(scope="module")
def ctrl(robot):
    return torchrc.WholeBodyController(robot)


class Noisy:
    """A protocol model: the controller's answer plus a fixed joint-space error (a bad guess)."""

    def __init__(self, ctrl, scale=0.05):
        self.ctrl, self.scale = ctrl, scale

    def predict(self, targets, offsets):
        q = self.ctrl.solve(torch.as_tensor(targets, dtype=torch.float64),
                            torch.as_tensor(offsets, dtype=torch.float64))
        g = torch.Generator().manual_seed(0)
        return q + self.scale * (torch.rand(q.shape, generator=g, dtype=q.dtype) * 2 - 1)


def test_refinement_is_the_controller_step(robot, ctrl):
    # the same code: k refinement steps from q0 == k controller steps from q0 (no early stop)
    x = circle(0.12, RIGHT_CENTER, 8)
    d = TRAIN_OFFSETS["x-off"].expand(8, 2, 3).to(torch.float64)
    q0 = ctrl.default_posture.expand(8, -1).clone()
    hy = HybridIK(None, robot, steps=4, tol=1e-12, controller=ctrl)
    q_h, res, taken = hy.refine(q0, x.double(), d)
    q = q0
    for _ in range(4):
        q, _, _ = ctrl.step(q, x.double(), d, hy.alpha, limit_speed=False)
    assert torch.equal(taken, torch.full((8,), 4))
    assert torch.allclose(q_h, q, atol=0, rtol=0)
    # the residual it reports is the robot's own forward kinematics
    tips = robot.tool_tips(q_h, d)
    assert torch.allclose(res, torch.linalg.vector_norm(tips - x.double(), dim=-1), atol=1e-12)


def test_solve_reaches_tolerance_and_matches_controller(robot, ctrl):
    x = circle(0.15, RIGHT_CENTER, 5)
    d = TRAIN_OFFSETS["y-off"].to(torch.float64)
    hy = HybridIK(Noisy(ctrl), robot, steps=5, tol=1e-4, controller=ctrl)
    for t in range(5):
        q = hy.solve(x[t], d)
        assert q.shape == (robot.dof,)
        tips = robot.tool_tips(q, d)
        assert torch.linalg.vector_norm(tips - x[t].double(), dim=-1).max() <= 1e-4
        assert hy.last_residual.max() <= 1e-4
        assert robot.within_limits(q).all()
        # the controller's own converged posture is the same solution (history-free redundancy
        # resolution), up to the posture drift allowed by the tolerance
        q_c = ctrl.solve(x[t].double(), d)
        assert (q - q_c).abs().max() < 0.05


def test_no_model_track_warm_starts(robot, ctrl):
    x = circle(0.1, RIGHT_CENTER, 30)
    d = TRAIN_OFFSETS["default"].to(torch.float64)
    hy = HybridIK(None, robot, steps=3, tol=1e-4, controller=ctrl)
    q = hy.track(x, d)
    assert q.shape == (30, robot.dof)
    # after the first samples (the approach from the default posture) every sample is in tolerance
    assert hy.last_residual[5:].max() <= 1e-4
    assert torch.equal(hy.predict(x, d), q)


def test_guess_needs_fewer_steps_than_no_model(robot, ctrl):
    x = torch.stack([circle(0.18, RIGHT_CENTER, 6)[t] for t in range(6)])
    d = TRAIN_OFFSETS["z-off"].to(torch.float64)
    guided = HybridIK(Noisy(ctrl, 0.02), robot, steps=10, tol=1e-4, controller=ctrl)
    blind = HybridIK(None, robot, steps=10, tol=1e-4, controller=ctrl)
    n_g = n_b = 0
    for t in range(6):
        guided.solve(x[t], d)
        blind.solve(x[t], d)
        n_g += int(guided.last_steps)
        n_b += int(blind.last_steps)
    assert n_g < n_b


def test_unreachable_target_best_effort(robot, ctrl):
    x = torch.tensor([[2.3, 0.2, 1.0], [2.3, -0.2, 1.0]], dtype=torch.float64)  # 2 m away
    hy = HybridIK(None, robot, steps=5, tol=1e-4, controller=ctrl)
    q = hy.solve(x, TRAIN_OFFSETS["default"])
    assert torch.isfinite(q).all() and robot.within_limits(q).all()
    assert hy.last_residual.min() > 1.0     # the residual says so


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_nan_inf_inputs_raise(robot, ctrl, bad):
    hy = HybridIK(None, robot, controller=ctrl)
    x = circle(0.1, RIGHT_CENTER, 4)[0].clone()
    x[1, 2] = bad
    with pytest.raises(ValueError, match="NaN or inf"):
        hy.solve(x, TRAIN_OFFSETS["default"])
    o = TRAIN_OFFSETS["default"].clone()
    o[0, 0] = bad
    with pytest.raises(ValueError, match="NaN or inf"):
        hy.track(circle(0.1, RIGHT_CENTER, 4), o)


def test_bad_arguments(robot, ctrl):
    with pytest.raises(ValueError, match="steps"):
        HybridIK(None, robot, steps=-1, controller=ctrl)
    with pytest.raises(ValueError, match="tol"):
        HybridIK(None, robot, tol=0, controller=ctrl)
    with pytest.raises(TypeError, match="predict"):
        HybridIK(object(), robot, controller=ctrl)
    with pytest.raises(ValueError, match=r"shape \(2, 3\)"):
        HybridIK(None, robot, controller=ctrl).solve(circle(0.1, RIGHT_CENTER, 4),
                                                     TRAIN_OFFSETS["default"])


def test_model_of_another_robot_is_refused(robot, ctrl):
    class Other:
        hparams = {"robot": "talos"}

        def predict(self, targets, offsets):
            raise AssertionError

    with pytest.raises(ValueError, match="talos.*asimo"):
        HybridIK(Other(), robot, controller=ctrl)


def test_record_target_equals_step_with_target():
    # feedback-error learning gives the teacher after the answer: same BPDC update either way
    u = torch.rand(20, 4, generator=torch.Generator().manual_seed(1))
    d = torch.rand(20, 3, generator=torch.Generator().manual_seed(2))
    nets = [torchrc.Reservoir.paper(4, 3, 40, seed=5) for _ in range(2)]
    opts = [torchrc.BPDC(n, lr=0.1) for n in nets]
    for n in nets:
        n.reset_state(1, generator=torch.Generator().manual_seed(0))
    for t in range(20):
        nets[0].step(u[t], target=d[t])
        opts[0].step()
        nets[1].step(u[t])
        nets[1].record_target(d[t])
        opts[1].step()
    assert torch.equal(nets[0].weight, nets[1].weight)
    with pytest.raises(ValueError, match="already has a target"):
        nets[1].record_target(d[0])
    with pytest.raises(RuntimeError, match="step first"):
        torchrc.Reservoir.paper(4, 3, 40, seed=5).record_target(d[0])


@pytest.mark.slow
def test_adaptation_reduces_feed_forward_error(robot, ctrl, tmp_path):
    # a briefly trained reservoir, then the hybrid loop on an offset it never saw
    from torchrc.data import training_set
    from torchrc.hybrid import ReservoirAdapter
    from torchrc.reservoir import make_learners, run_epoch, steps_per_epoch

    model = torchrc.ReservoirIK(n_reservoir=200, seed=0)
    ts = training_set()
    u, d = ts.u.float(), ts.d.float()
    net = model.reservoir
    mean, std = u.mean(0), u.std(0).clamp_min(1e-6)
    net.set_input_encoding(centre=mean, scale=std / 0.1)
    bpdc, ip, sch = make_learners(net, 6 * steps_per_epoch(u.shape[0]), bpdc_lr=(0.25, 0.03))
    for _ in range(6):
        run_epoch(net, u, d, bpdc, ip, sch)
    x = circle(0.1, RIGHT_CENTER, 64)
    o = torch.tensor([[0.05, 0.0, 0.0], [0.16, 0.0, 0.0]])      # right tool 16 cm along x
    hy = HybridIK(model, robot, steps=3, tol=1e-4, controller=ctrl)
    before = torchrc.tool_tip_error(robot, model.predict(x, o), x, o)
    learner = ReservoirAdapter(model, bpdc_lr=0.05)
    for _ in range(6):
        q = hy.track(x, o, adapt=True, learner=learner)
        assert hy.last_residual.max() < 1e-3 and robot.within_limits(q).all()
    after = torchrc.tool_tip_error(robot, model.predict(x, o), x, o)
    assert after < 0.8 * before   # measured: 1.49 -> 1.01 cm
