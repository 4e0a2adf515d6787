"""scripts/sweep_floor.py: the floor model is what the sweeps measure, and a floor (checked
against finite differences of eq. (6) and a random search within the limits)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
import torch

import torchrc
from torchrc.eval.sweeps import Case, evaluate
from torchrc.robot.metrics import tool_tip_distances

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "sweep_floor.py"


@pytest.fixture(scope="module")
def floor_mod():
    spec = importlib.util.spec_from_file_location("sweep_floor", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def robot():
    return torchrc.load_robot("asimo")


def _case(robot, right_shift: float) -> Case:
    """Two samples: the training centres, the right target moved ``right_shift`` m along y."""
    from torchrc.data import LEFT_CENTER, RIGHT_CENTER, TRAIN_OFFSETS

    x = torch.tensor([LEFT_CENTER, RIGHT_CENTER], dtype=torch.float64)
    x = torch.stack([x, x + torch.tensor([[0.0, 0.0, 0.0], [0.0, -0.05, 0.02]])])
    x[:, 1, 1] -= right_shift
    return Case("probe", 0.0, "default", x, TRAIN_OFFSETS["default"])


def test_reachable_targets_have_a_zero_floor_and_the_rows_are_the_sweeps(floor_mod, robot):
    floor = floor_mod.FloorIK(robot)
    case = _case(robot, 0.0)
    row = evaluate(floor, robot, [case], "floor")[0]
    q = floor.predict(case.targets, case.offsets)
    assert robot.within_limits(q).all()
    assert row["error"] == pytest.approx(
        float(tool_tip_distances(robot, q, case.targets, case.offsets).mean()), rel=1e-12)
    assert row["error"] < 1e-6 and floor.last_stats["floor"] <= floor.last_stats["controller"]


def test_an_unreachable_target_is_optimised_to_a_box_constrained_minimum(floor_mod, robot):
    floor = floor_mod.FloorIK(robot, restarts=2)
    case = _case(robot, 1.5)                       # the right target 1.5 m beyond the centre
    q = floor.predict(case.targets, case.offsets)
    stats = floor.last_stats
    assert stats["optimised"] == 2 and stats["floor"] <= stats["controller"] + 1e-12
    assert stats["floor"] > 0.3                    # out of reach: a real residual
    err = floor.errors(q, case.targets, case.offsets)
    # no random posture within the limits does better (an independent search)
    g = torch.Generator().manual_seed(0)
    lo, hi = robot.lower.double(), robot.upper.double()
    for t in range(2):
        qr = lo + (hi - lo) * torch.rand(2000, robot.dof, generator=g, dtype=torch.float64)
        er = tool_tip_distances(robot, qr, case.targets[t].expand(2000, 2, 3),
                                case.offsets).mean(-1)
        assert float(err[t]) <= float(er.min()) + 1e-9
    # a minimum within the box to 1 µm: no coordinate move of 0.1 mrad ... 0.1 rad, either way
    # (kept inside the limits), lowers eq. (6) by more than 1e-6 m
    for t in range(2):
        x = case.targets[t:t + 1]
        f0 = float(floor.errors(q[t:t + 1], x, case.offsets)[0])
        for j in range(robot.dof):
            for step in (1e-4, -1e-4, 1e-3, -1e-3, 1e-2, -1e-2, 0.1, -0.1):
                v = q[t].clone()
                v[j] = torch.clamp(v[j] + step, lo[j], hi[j])
                gain = f0 - float(floor.errors(v[None], x, case.offsets)[0])
                assert gain < 1e-6, (t, j, step, gain)


def test_target_cases_are_the_sweep_points_of_the_targets(floor_mod, robot):
    from torchrc.data import placement

    cases = floor_mod.target_cases(placement(robot))
    keys = {(c.sweep, c.parameter) for c in cases}
    assert keys == {("spatial", 0.2), ("tool", 0.15), ("test-circle", 0.0), ("test-line", 0.0),
                    ("test-static", 0.0)}
    assert len(floor_mod.target_cases(placement(robot), full=True)) > len(cases)
