"""torchrc.data: Table II, patterns, the training set, the cache, the DataModule."""

import math
import shutil

import pytest
import torch

import torchrc
import torchrc.data as D
from torchrc.robot.control import WholeBodyController

MM = 1e-3


@pytest.fixture(scope="module")
def shared_cache(tmp_path_factory):
    # shared with tests/test_control.py: the full training set is generated once per session
    return tmp_path_factory.getbasetemp() / "torchrc-cache"


@pytest.fixture(scope="module")
def ts(shared_cache):
    return D.training_set(cache_dir=shared_cache)


# --------------------------------------------------------------------- Table II
def test_table_ii_exact():
    t = torch.float64
    left = torch.tensor([0.05, 0.0, 0.0], dtype=t)
    want_train = {"default": (0.05, 0, 0), "x-off": (0.1, 0, 0), "y-off": (0.05, 0.05, 0),
                  "z-off": (0.05, 0, 0.05)}
    want_test = {"x-test": (0.15, 0, 0), "y-test": (0.05, 0.1, 0), "z-test": (0.05, 0, 0.1)}
    assert list(D.TRAIN_OFFSETS) == list(want_train)
    assert list(D.TEST_OFFSETS) == list(want_test)
    for table, want in ((D.TRAIN_OFFSETS, want_train), (D.TEST_OFFSETS, want_test)):
        for name, right in want.items():
            o = table[name]
            assert o.shape == (2, 3) and o.is_floating_point()
            assert torch.equal(o[0], left), name
            assert torch.equal(o[1], torch.tensor(right, dtype=t)), name


def test_sweep_offsets():
    o = D.sweep_offset("xyz", 0.1)
    assert torch.equal(o[0], D.TRAIN_OFFSETS["default"][0])
    step = o[1] - torch.tensor(D.DEFAULT_OFFSET, dtype=torch.float64)
    assert torch.allclose(step, torch.full((3,), 0.1 / math.sqrt(3), dtype=torch.float64))
    assert torch.allclose(D.sweep_offset("x", 0.05), D.TRAIN_OFFSETS["x-off"])
    assert torch.allclose(D.sweep_offset("y", 0.1), D.TEST_OFFSETS["y-test"])
    assert torch.allclose(D.sweep_offset((0, 0, 2.0), 0.1), D.TEST_OFFSETS["z-test"])
    assert D.sweep_offsets("z", [0, 0.05, 0.1]).shape == (3, 2, 3)
    with pytest.raises(ValueError, match="length"):
        D.sweep_offset("x", -0.1)
    with pytest.raises(KeyError, match="direction"):
        D.sweep_offset("w", 0.1)
    with pytest.raises(ValueError, match="non-zero"):
        D.sweep_offset((0, 0, 0), 0.1)


# --------------------------------------------------------------------- patterns
def test_training_pattern_geometry():
    P = D.training_pattern()
    assert P.shape == (256, 2, 3) and P.dtype == torch.float64
    assert torch.all(P[..., 0] == D.PLANE_X)
    for h, c in enumerate((D.LEFT_CENTER, D.RIGHT_CENTER)):
        r = torch.linalg.vector_norm(P[:, h] - torch.tensor(c, dtype=torch.float64), dim=-1)
        assert torch.allclose(r, torch.full_like(r, 0.10))
    assert D.LEFT_CENTER == (D.PLANE_X, 0.25, 0.75) and D.RIGHT_CENTER == (D.PLANE_X, -0.25, 0.75)


def test_training_pattern_is_closed():
    P = D.training_pattern()
    step = torch.linalg.vector_norm(P[1:] - P[:-1], dim=-1)     # (255, 2)
    wrap = torch.linalg.vector_norm(P[0] - P[-1], dim=-1)        # (2,)
    # every step of each hand (wrap-around included) has the same chord length
    assert torch.allclose(step, step[0].expand_as(step))
    assert torch.allclose(wrap, step[0])
    # the next sample after 256 is sample 1: the same motion continued for twice as long repeats it
    P2 = D.training_pattern(n=512, revolutions=(4, -6))
    assert torch.allclose(P2[:256], P) and torch.allclose(P2[256:], P)
    # different speeds: the right hand goes 1.5x as far per sample as the left
    assert torch.allclose(step[0, 1] / step[0, 0], torch.tensor(1.5, dtype=torch.float64),
                          atol=1e-3)


def test_training_pattern_covers_all_quadrant_combinations():
    P = D.training_pattern()
    rel = P - torch.tensor([D.LEFT_CENTER, D.RIGHT_CENTER], dtype=torch.float64)
    up = rel[..., 2] > 0           # (256, 2) top/down of each hand
    side = rel[..., 1] > 0         # left/right of each hand
    vertical = {(bool(a), bool(b)) for a, b in up.tolist()}
    lateral = {(bool(a), bool(b)) for a, b in side.tolist()}
    assert len(vertical) == 4 and len(lateral) == 4
    quadrants = {(2 * int(u[0]) + int(s[0]), 2 * int(u[1]) + int(s[1]))
                 for u, s in zip(up.tolist(), side.tolist())}
    assert len(quadrants) == 16      # every quadrant of one hand with every quadrant of the other


def test_test_trajectories():
    C = D.circle(0.2, n=100)
    assert C.shape == (100, 2, 3)
    assert torch.allclose(C[:, 0], torch.tensor(D.LEFT_CENTER, dtype=torch.float64).expand(100, 3))
    r = torch.linalg.vector_norm(C[:, 1] - torch.tensor(D.RIGHT_CENTER, dtype=torch.float64), dim=-1)
    assert torch.allclose(r, torch.full_like(r, 0.2))
    L = D.line((0.3, -0.4, 0.8), (0.3, -0.1, 0.8), n=7)
    assert L.shape == (7, 2, 3)
    assert torch.allclose(L[0, 1], torch.tensor([0.3, -0.4, 0.8], dtype=torch.float64))
    assert torch.allclose(L[-1, 1], torch.tensor([0.3, -0.1, 0.8], dtype=torch.float64))
    assert torch.allclose(L[1:, 1] - L[:-1, 1], (L[1, 1] - L[0, 1]).expand(6, 3))
    both = D.line(torch.zeros(2, 3), torch.ones(2, 3), n=3)
    assert torch.allclose(both[1], torch.full((2, 3), 0.5, dtype=torch.float64))
    S = D.static(torch.tensor([D.LEFT_CENTER, D.RIGHT_CENTER]), n=5)
    assert S.shape == (5, 2, 3)


@pytest.mark.parametrize("call, match", [
    (lambda: D.circle(-0.1), "radius"),
    (lambda: D.circle(float("nan")), "radius"),
    (lambda: D.circle(0.1, n=0), "n must"),
    (lambda: D.circle(0.1, center=(0, 0)), "center"),
    (lambda: D.circle(0.1, left=(0.0, float("inf"), 0.0)), "left"),
    (lambda: D.line((0, 0, 0), (1, 1), n=3), "shape"),
    (lambda: D.line((0, 0, 0), (1, 1, float("nan")), n=3), "NaN"),
    (lambda: D.static(torch.zeros(3, 3)), "shape"),
    (lambda: D.training_pattern(n=-4), "n must"),
    (lambda: D.training_pattern(radius=-1), "radius"),
    (lambda: D.training_pattern(revolutions=(2, 0.5)), "revolutions"),
    (lambda: D.offset((0.1, 0)), "shape"),
])
def test_bad_parameters_raise(call, match):
    with pytest.raises(ValueError, match=match):
        call()


# --------------------------------------------------------------------- training set
def test_training_set(robot, ts):
    assert ts.u.shape == (1024, 12) and ts.d.shape == (1024, 15)
    assert ts.targets.shape == (1024, 2, 3) and ts.offsets.shape == (1024, 2, 3)
    assert ts.names == ["default", "x-off", "y-off", "z-off"]
    assert ts.residual.shape == (1024, 2)
    P = D.training_pattern()
    for i, name in enumerate(ts.names):
        seg = ts.segment(name)
        assert seg == slice(256 * i, 256 * (i + 1))
        assert torch.equal(ts.targets[seg], P)
        assert torch.equal(ts.offsets[seg], D.TRAIN_OFFSETS[name].expand(256, 2, 3))
    # u layout [o_left, o_right, e_left, e_right] as the models build it
    assert torch.equal(ts.u, torchrc.data.inputs.as_inputs(ts.targets, ts.offsets, dtype=torch.float64))
    assert torch.equal(ts.u[:, 3:6], ts.offsets[:, 1]) and torch.equal(ts.u[:, 9:], ts.targets[:, 1])
    # ground truth reaches the targets (independent FK) and respects the limits
    dist = torch.linalg.vector_norm(robot.tool_tips(ts.d, ts.offsets) - ts.targets, dim=-1)
    assert dist.max() <= MM
    assert torch.allclose(dist, ts.residual, atol=1e-12)
    assert robot.within_limits(ts.d).all()
    # different offsets give different postures of the right arm for the same targets
    dq = (ts.d[ts.segment("x-off")] - ts.d[ts.segment("default")]).abs().amax(0)
    assert dq[robot.joint_names.index("r_elbow")] > 0.05
    with pytest.raises(KeyError, match="x-test"):
        ts.segment("x-test")


def _copy_robot(tmp_path, name="a.urdf", arm=None):
    src = torchrc.robots.urdf_path("asimo")
    dst = tmp_path / name
    shutil.copy(src, dst)
    if arm is not None:  # change the upper arm length of both arms
        text = dst.read_text().replace('<origin xyz="0 0 -0.24" rpy="0 0 0"/>',
                                       f'<origin xyz="0 0 -{arm}" rpy="0 0 0"/>')
        dst.write_text(text)
    return torchrc.load_robot(dst, left_tip="l_wrist_point", right_tip="r_wrist_point")


def test_cache_reused_and_invalidated(tmp_path):
    cache = tmp_path / "cache"
    pat = D.training_pattern(n=12)
    robot = _copy_robot(tmp_path)
    a = D.training_set(robot, pattern=pat, cache_dir=cache)
    assert not a.from_cache and len(list(cache.glob("training_set-*.pt"))) == 1
    b = D.training_set(robot, pattern=pat, cache_dir=cache)
    assert b.from_cache and b.key == a.key and torch.equal(a.d, b.d)
    # the URDF changes: a new key, regenerated, different ground truth
    robot2 = _copy_robot(tmp_path, name="b.urdf", arm=0.25)
    c = D.training_set(robot2, pattern=pat, cache_dir=cache)
    assert not c.from_cache and c.key != a.key
    assert not torch.allclose(a.d, c.d)
    # controller settings and the pattern are part of the key too
    ctrl = WholeBodyController(robot, substeps=5)
    assert D.training_set(controller=ctrl, pattern=pat, cache_dir=cache).key != a.key
    assert D.training_set(robot, pattern=D.training_pattern(n=13), cache_dir=cache).key != a.key
    # a corrupted entry is regenerated
    for f in cache.glob("training_set-*.pt"):
        f.write_bytes(b"garbage")
    d = D.training_set(robot, pattern=pat, cache_dir=cache)
    assert not d.from_cache and torch.equal(d.d, a.d)
    assert D.training_set(robot, pattern=pat, cache_dir=cache).from_cache


def test_cache_dir_from_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCHRC_CACHE", str(tmp_path / "env"))
    assert D.cache_dir() == tmp_path / "env" / "data"     # torchrc.cachedir's private "data"
    monkeypatch.delenv("TORCHRC_CACHE")
    assert D.cache_dir().parts[-3:] == (".cache", "torchrc", "data")
    monkeypatch.setenv("TORCHRC_CACHE", str(tmp_path / "env"))
    robot = _copy_robot(tmp_path)
    D.training_set(robot, pattern=D.training_pattern(n=4))
    assert len(list((tmp_path / "env" / "data").glob("training_set-*.pt"))) == 1


def test_training_set_bad_inputs(robot):
    with pytest.raises(ValueError, match="pattern"):
        D.training_set(robot, pattern=torch.zeros(5, 3), cache=False)
    with pytest.raises(ValueError, match="offsets"):
        D.training_set(robot, offsets={}, cache=False)
    with pytest.raises(ValueError, match="settle_cycles"):
        D.training_set(robot, settle_cycles=-1, cache=False)
    other = torchrc.load_robot("asimo")
    with pytest.raises(ValueError, match="different robot"):
        D.training_set(other, controller=WholeBodyController(robot), cache=False)


# --------------------------------------------------------------------- ground truth
def test_ground_truth_line_and_static(robot):
    L = D.line((0.3, -0.45, 0.75), (0.3, -0.05, 0.75), n=20)
    off = D.TEST_OFFSETS["z-test"]
    q, res = D.ground_truth(L, off, robot, return_residual=True)
    assert q.shape == (20, 15)
    dist = torch.linalg.vector_norm(robot.tool_tips(q, off) - L, dim=-1)
    assert dist.max() <= MM and res.max() <= MM      # no approach with settle="solve"
    S = D.static(torch.tensor([D.LEFT_CENTER, D.RIGHT_CENTER]), n=3)
    qs = D.ground_truth(S, D.TRAIN_OFFSETS["x-off"], robot)
    assert (qs[1:] - qs[0]).abs().max() < 1e-4       # a static target holds still
    with pytest.raises(ValueError, match="settle"):
        D.ground_truth(S, off, robot, settle="twice")
    with pytest.raises(ValueError, match="targets"):
        D.ground_truth(torch.full((3, 2, 3), float("nan")), off, robot)


def test_ground_truth_cycle_is_periodic(robot):
    C = D.circle(0.1, n=40)
    O = torch.stack([D.TRAIN_OFFSETS["default"], D.TEST_OFFSETS["y-test"]])
    q = D.ground_truth(C.expand(2, 40, 2, 3), O, robot, settle="cycle")
    assert q.shape == (2, 40, 15)
    steps = (q[:, 1:] - q[:, :-1]).abs().amax(-1)
    wrap = (q[:, 0] - q[:, -1]).abs().amax(-1)
    assert (wrap <= steps.amax(-1) * 1.05).all()


# --------------------------------------------------------------------- DataModule
def test_paperdata_sequence(ts, shared_cache):
    dm = D.PaperData(mode="sequence", cache_dir=str(shared_cache))
    dm.prepare_data()
    dm.setup("fit")
    loader = dm.train_dataloader()
    batches = list(loader)
    assert len(batches) == 1
    u, d = batches[0]
    assert isinstance(batches[0], tuple)
    assert u.shape == (1024, 12) and d.shape == (1024, 15)
    assert u.dtype == torch.float32 and d.dtype == torch.float32
    assert torch.equal(u, ts.u.float()) and torch.equal(d, ts.d.float())
    assert torch.allclose(dm.input_mean, ts.u.float().mean(0))
    assert dm.input_std.shape == (12,) and dm.output_std.shape == (15,)
    # the left offset never changes: std 1, so normalising cannot divide by 0
    assert torch.equal(dm.input_std[:3], torch.ones(3))
    assert (dm.output_std > 0).all()


def test_paperdata_samples(ts, shared_cache):
    dm = D.PaperData(mode="samples", batch_size=100, cache_dir=str(shared_cache), seed=1)
    dm.setup()
    batches = list(dm.train_dataloader())
    assert len(batches) == 11
    u = torch.cat([b[0] for b in batches])
    d = torch.cat([b[1] for b in batches])
    assert u.shape == (1024, 12) and d.shape == (1024, 15) and u.dtype == torch.float32
    assert not torch.equal(u, ts.u.float())                       # shuffled
    rows = sorted(map(tuple, torch.cat([u, d], 1).tolist()))
    ref = sorted(map(tuple, torch.cat([ts.u, ts.d], 1).float().tolist()))
    assert rows == ref                                              # a permutation of the pairs
    with pytest.raises(ValueError, match="mode"):
        D.PaperData(mode="windows")
    with pytest.raises(ValueError, match="batch_size"):
        D.PaperData(mode="samples", batch_size=0)


# --------------------------------------------------------------------- figures
def test_groundtruth_figures(tmp_path):
    from torchrc.paper.figures.groundtruth import figure_2a, figure_2b, figure_4

    ctrl = D.default_controller()
    for name, make in (("fig2a", lambda p: figure_2a(controller=ctrl, path=p)),
                       ("fig2b", lambda p: figure_2b(controller=ctrl, n=9, postures=3, path=p)),
                       ("fig4", lambda p: figure_4(path=p))):
        path = tmp_path / f"{name}.png"
        fig = make(path)
        assert fig is not None and path.stat().st_size > 10_000
    with pytest.raises(ValueError, match="target"):
        figure_2a(controller=ctrl, target=torch.zeros(3))


def test_groundtruth_figures_from_given_postures(tmp_path):
    """reproduce draws Fig. 2a / 2b from the sweep reference postures it holds (no new solve)."""
    from torchrc.paper.figures.groundtruth import figure_2a, figure_2b

    ctrl = D.default_controller()
    robot = ctrl.robot
    tgt = torch.tensor(D.STATIC_TARGET, dtype=torch.float64)
    q = {n: ctrl.solve(tgt, o) for n, o in D.TEST_OFFSETS.items()}
    assert figure_2a(robot, postures=q, path=tmp_path / "a.png") is not None
    line = D.line(D.LINE_START, D.LINE_END, 9)
    qline = ctrl.track(line, D.TEST_OFFSETS["z-test"])
    assert figure_2b(robot, n=9, postures=3, q=qline, path=tmp_path / "b.png") is not None
    assert (tmp_path / "b.png").stat().st_size > 10_000
    with pytest.raises(ValueError, match="q must have shape"):
        figure_2b(robot, n=9, q=qline[:5])
    with pytest.raises(KeyError, match="no entry"):
        figure_2a(robot, postures={"x-test": q["x-test"]})
