"""The public names of the design card (shared/design.md, "Public API") exist and work together."""

import torch

import torchrc


def test_contract_names():
    for name in ("load_robot", "load_model", "WholeBodyController", "tool_tip_error", "HybridIK",
                 "BPDC", "IntrinsicPlasticity", "Reservoir", "ReservoirIK", "data"):
        assert hasattr(torchrc, name), name
    for name in ("TRAIN_OFFSETS", "TEST_OFFSETS", "training_pattern"):
        assert hasattr(torchrc.data, name), name


def test_contract_shapes():
    robot = torchrc.load_robot("asimo")
    n = len(robot.joint_names)
    assert robot.lower.shape == robot.upper.shape == (n,)
    assert len(robot.tip_links) == 2
    q = torch.zeros(4, n, dtype=torch.float64)
    o = torchrc.data.TRAIN_OFFSETS["x-off"]
    assert robot.tool_tips(q, o).shape == (4, 2, 3)
    assert robot.jacobian(q, o).shape == (4, 6, n)
    P = torchrc.data.training_pattern()
    assert P.shape == (256, 2, 3)
    ctrl = torchrc.WholeBodyController(robot)
    q = ctrl.track(P[:5], o)
    assert q.shape == (5, n)
    assert torchrc.tool_tip_error(robot, q, P[:5], o) < 0.2
    hybrid = torchrc.HybridIK(None, robot, steps=3, tol=1e-4)
    assert hybrid.solve(P[0], o).shape == (n,)
    assert hybrid.track(P[:5], o).shape == (5, n)
    assert hybrid.predict(P[:5], o).shape == (5, n)
