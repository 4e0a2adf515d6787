"""Goal babbling (torchrc.babbling): weights, stream, reproducibility, limits, learning, bad input."""

from __future__ import annotations

import math

import pytest
import torch

import torchrc
from torchrc.babbling import (
    BabblingTicks,
    GoalBabbling,
    GoalStream,
    efficiency_weights,
    home_vector,
)
from torchrc.babbling.module import encoding_stats
from torchrc.data import TRAIN_OFFSETS


@pytest.fixture(autouse=True)
def _one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="module")
def robot():
    return torchrc.load_robot("asimo")


# ---------------------------------------------------------------------- efficiency weights
def test_efficiency_weights_hand_computed():
    g0 = torch.zeros(2, 3, dtype=torch.float64)
    g1 = g0.clone()
    g1[1] = torch.tensor([0.0, 0.01, 0.0], dtype=torch.float64)            # intended: right hand 1 cm along +y
    x0 = torch.zeros(2, 3, dtype=torch.float64)
    x1 = x0.clone()
    x1[1] = torch.tensor([0.0, 0.003, 0.004], dtype=torch.float64)         # observed: 5 mm, cos = 0.6
    q0 = torch.zeros(15, dtype=torch.float64)
    q1 = q0.clone()
    q1[5], q1[6] = 0.03, 0.04                          # joint motion 0.05 rad
    w, w_dir, w_eff = efficiency_weights(g0, g1, x0, x1, q0, q1, eff_scale=0.2)
    # w_dir = (1 + 0.6)/2 = 0.8; w_eff = 0.005 / (0.2 * 0.05) = 0.5; w = 0.4
    assert float(w_dir) == pytest.approx(0.8, abs=1e-12)
    assert float(w_eff) == pytest.approx(0.5, abs=1e-12)
    assert float(w) == pytest.approx(0.4, abs=1e-12)
    # opposite direction -> 0; an efficient movement is capped at 1
    w, w_dir, _ = efficiency_weights(g0, g1, x0, -x1, q0, q1, eff_scale=0.2)
    assert float(w_dir) == pytest.approx(0.2, abs=1e-12)
    _, _, w_eff = efficiency_weights(g0, g1, x0, x1, q0, q1 * 0.01, eff_scale=0.2)
    assert float(w_eff) == 1.0
    # degenerate: no joint motion -> w_eff 0; no goal motion -> w_dir 1/2
    w, _, w_eff = efficiency_weights(g0, g1, x0, x1, q0, q0)
    assert float(w_eff) == 0.0 and float(w) == 0.0
    _, w_dir, _ = efficiency_weights(g0, g0, x0, x1, q0, q1)
    assert float(w_dir) == 0.5


def test_efficiency_weights_batched_and_bad_input():
    g = torch.rand(7, 2, 3, dtype=torch.float64)
    q = torch.rand(7, 15, dtype=torch.float64)
    w, wd, we = efficiency_weights(g[:-1], g[1:], g[:-1], g[1:], q[:-1], q[1:], eff_scale=1e3)
    assert w.shape == (6,)
    assert torch.allclose(wd, torch.ones(6, dtype=torch.float64))  # observed == intended
    with pytest.raises(ValueError, match="eff_scale"):
        efficiency_weights(g[0], g[1], g[0], g[1], q[0], q[1], eff_scale=0.0)
    with pytest.raises(ValueError, match="x must have shape"):
        efficiency_weights(g[0], g[1], g[0], q[1], q[0], q[1])
    bad = g[1].clone()
    bad[0, 0] = float("nan")
    with pytest.raises(ValueError, match="goal contains NaN"):
        efficiency_weights(g[0], bad, g[0], g[1], q[0], q[1])


# ---------------------------------------------------------------------- goal stream
def _stream(seed=0, **kw):
    return GoalStream(torch.full((15,), 0.05, dtype=torch.float64),
                      torch.tensor([[0.3, 0.25, 0.75], [0.3, -0.25, 0.75]], dtype=torch.float64),
                      seed, **kw)


def test_stream_is_seeded_and_splits_consistently():
    a = _stream(3).take(700)
    b1, b2 = _stream(3).take(300), None
    s = _stream(3)
    b1, b2 = s.take(300), s.take(400)
    for f in ("goals", "offsets", "noise", "home", "start"):
        assert torch.equal(getattr(a, f), torch.cat([getattr(b1, f), getattr(b2, f)])), f
    c = _stream(4).take(700)
    assert not torch.equal(a.goals, c.goals)


def test_stream_goals_are_continuous_paths():
    c = _stream(0, home_prob=0.3).take(3000)
    step = (c.goals[1:] - c.goals[:-1]).norm(dim=-1).max(dim=-1).values
    moving = c.home[1:] == 0
    # circles: 3 revolutions of a 0.12 m circle in >= 64 samples move at most ~3.6 cm/sample;
    # connections and lines at most 1.5 x step
    assert float(step[moving].max()) < 0.04
    # goals stay in the plane, within the disks (+ jitter) around the two centres
    assert torch.allclose(c.goals[..., 0], torch.full_like(c.goals[..., 0], 0.30))
    centres = torch.tensor([[0.3, 0.25, 0.75], [0.3, -0.25, 0.75]], dtype=torch.float64)
    far = (c.goals - centres).norm(dim=-1)
    homes = c.home > 0
    assert float(far[~homes].max()) <= 0.12 + 0.02 + 1e-9
    # offsets around the four training ones, left fixed; the home returns end at 1
    assert torch.allclose(c.offsets[:, 0], TRAIN_OFFSETS["default"][0].expand(3000, 3))
    train = torch.stack([o[1] for o in TRAIN_OFFSETS.values()])
    nearest = (c.offsets[:, 1, None] - train).norm(dim=-1).min(dim=-1).values
    assert float(nearest.max()) < 0.06
    assert float(c.home.max()) == 1.0 and homes.any()


def test_stream_unreachable_goals_are_out_of_reach():
    c = _stream(0, unreachable=1.0).take(500)
    centres = torch.tensor([[0.3, 0.25, 0.75], [0.3, -0.25, 0.75]], dtype=torch.float64)
    assert c.unreachable.all()
    ends = (c.goals - centres).norm(dim=-1).max()
    assert float(ends) > 0.55


@pytest.mark.parametrize("kw, match", [
    (dict(step=0.0), "step"), (dict(home_prob=1.5), "home_prob"),
    (dict(unreachable=-0.1), "unreachable"), (dict(home_steps=0), "home_steps"),
    (dict(noise_corr=1.0), "noise_corr"), (dict(radius=float("nan")), "radius"),
])
def test_stream_rejects_bad_arguments(kw, match):
    with pytest.raises(ValueError, match=match):
        _stream(0, **kw)
    with pytest.raises(ValueError, match="n must be a positive int"):
        _stream(0).take(0)


def test_encoding_stats_are_isotropic_per_vector():
    c = _stream(0).take(2000)
    u = torchrc.data.inputs.as_inputs(c.goals, c.offsets, dtype=torch.float64)
    mean, std = encoding_stats(u)
    assert torch.equal(std[:3], torch.ones(3, dtype=torch.float64))  # the constant left offset
    for k in range(1, 4):
        assert torch.allclose(std[3 * k:3 * k + 3], std[3 * k].expand(3))
    assert float(std[6]) > 0.02  # not the ~1 mm depth std of in-plane goals


# ---------------------------------------------------------------------- module
def _small(**kw):
    base = dict(learner="reservoir", n_reservoir=100, chunk=200, seed=0)
    base.update(kw)
    return GoalBabbling(**base)


def test_same_seed_same_postures_and_weights():
    runs = []
    for _ in range(2):
        m = _small()
        m.prepare(2000)
        outs = [m.babble() for _ in range(3)]
        runs.append((torch.cat([o["q"] for o in outs]), torch.cat([o["w"] for o in outs])))
    assert torch.equal(runs[0][0], runs[1][0])
    assert torch.equal(runs[0][1], runs[1][1])
    m = _small(seed=1)
    m.prepare(2000)
    assert not torch.equal(m.babble()["q"], runs[0][0][:200])


def test_postures_respect_limits_and_return_home(robot):
    m = _small(noise=0.3, home_prob=0.5, chunk=300)  # big noise: many postures hit a limit
    m.prepare(3000)
    home = home_vector(robot)
    saw_limit = saw_home = False
    for _ in range(4):
        o = m.babble()
        assert robot.within_limits(o["q"]).all()
        saw_limit |= o["at_limit"] > 0
        at_home = o["home"] >= 1.0
        if at_home.any():
            saw_home = True
            assert torch.allclose(o["q"][at_home], home.expand(int(at_home.sum()), 15))
            assert torch.allclose(o["w"][at_home], torch.ones(int(at_home.sum()),
                                                              dtype=o["w"].dtype))
        assert (o["w"][(o["home"] > 0) & (o["home"] < 1)] == 0).all()
    assert saw_limit and saw_home
    p = torchrc.data.training_pattern()
    q = m.predict(p * 3.0, TRAIN_OFFSETS["x-off"])  # far outside: still within the limits
    assert robot.within_limits(q.double(), tol=1e-6).all()  # float32 rounding of the limits


@pytest.mark.parametrize("learner, n, factor", [("reservoir", 16000, 0.65), ("mlp", 6000, 0.2)])
def test_short_babbling_run_reduces_the_error(learner, n, factor):
    m = GoalBabbling(learner=learner, seed=0, chunk=500)
    m.prepare(n)
    before = sum(m.training_error().values()) / 4
    for _ in range(n // 500):
        m.babble()
    after = sum(m.training_error().values()) / 4
    assert before > 0.08  # the home posture misses the 10 cm circles
    assert after < factor * before, (before, after)


def test_unreachable_goals_do_not_diverge(robot):
    m = _small(unreachable=0.5, chunk=500)
    m.prepare(3000)
    saw = False
    for _ in range(6):
        o = m.babble()
        assert torch.isfinite(o["q"]).all() and torch.isfinite(o["w"]).all()
        assert robot.within_limits(o["q"]).all()
        saw |= bool(o["unreachable"].any())
    assert saw
    errs = m.training_error()
    assert all(math.isfinite(v) and v < 0.5 for v in errs.values())


@pytest.mark.parametrize("kw, match", [
    (dict(learner="gru"), "learner must be one of"), (dict(chunk=0), "chunk"),
    (dict(noise=-1.0), "noise"), (dict(eff_scale=0.0), "eff_scale"),
    (dict(home_weight=2.0), "home_weight"), (dict(unreachable=1.5), "unreachable"),
    (dict(total_postures=0), "total_postures"), (dict(mlp_hidden=(), learner="mlp"), "hidden"),
])
def test_bad_module_arguments_raise(kw, match):
    with pytest.raises(ValueError, match=match):
        _small(**kw)
    with pytest.raises(ValueError, match="chunks_per_epoch"):
        BabblingTicks(0)


def test_bad_predict_input_raises():
    m = _small()
    with pytest.raises(ValueError, match="targets"):
        m.predict(torch.zeros(5, 3), TRAIN_OFFSETS["default"])
    bad = torchrc.data.training_pattern()[:4].clone()
    bad[1, 0, 0] = float("nan")
    with pytest.raises(ValueError, match="NaN"):
        m.predict(bad, TRAIN_OFFSETS["default"])
    with pytest.raises(KeyError, match="unknown joint"):
        _small(home_posture={"tail": 0.1})


def test_lightning_fit_checkpoint_loads_and_predicts(tmp_path):
    import lightning as L

    m = _small(chunk=100, eval_every=2)
    trainer = L.Trainer(max_epochs=2, default_root_dir=tmp_path, enable_progress_bar=False,
                        enable_model_summary=False, logger=False)
    trainer.fit(m, datamodule=BabblingTicks(2))
    assert int(m.postures) == 400 and len(m.curve) >= 1
    path = tmp_path / "b.ckpt"
    trainer.save_checkpoint(path)
    loaded = torchrc.load_model(path)
    p = torchrc.data.training_pattern()[:50]
    assert torch.equal(loaded.predict(p, TRAIN_OFFSETS["y-off"]), m.predict(p, TRAIN_OFFSETS["y-off"]))
    assert int(loaded.postures) == 400


#: What tests/test_cli.py's TINY needs for the packaged babbling config (see docs/babbling.md).
TINY_CLI = ["--trainer.max_epochs", "1", "--data.init_args.chunks_per_epoch", "2",
            "--model.init_args.chunk", "50", "--model.init_args.n_reservoir", "30"]


def test_cli_fit_babbling_config(tmp_path):
    from torchrc.cli import main

    main(["fit", "--config", "babbling", "--trainer.default_root_dir", str(tmp_path),
          "--trainer.enable_progress_bar", "false", *TINY_CLI])
    ckpts = list(tmp_path.rglob("babbling-*.ckpt"))
    assert len(ckpts) == 1, list(tmp_path.rglob("*"))
    model = torchrc.load_model(ckpts[0])
    assert int(model.postures) == 100
    targets = torchrc.data.circle(0.1, n=8)
    q = model.predict(targets, TRAIN_OFFSETS["x-off"])
    assert q.shape == (8, 15) and torch.isfinite(q).all()
    torch.testing.assert_close(model.predict(targets, TRAIN_OFFSETS["x-off"]), q)


def test_passive_peer_learns_without_changing_the_learner():
    plain, with_peer = _small(chunk=500), _small(chunk=500, peer=True)
    for m in (plain, with_peer):
        m.prepare(4000)
    before = sum(with_peer.peer_training_error().values()) / 4
    for _ in range(8):
        a, b = plain.babble(), with_peer.babble()
        assert torch.equal(a["q"], b["q"]) and torch.equal(a["w"], b["w"])
    after = sum(with_peer.peer_training_error().values()) / 4
    assert after < 0.8 * before, (before, after)
    with pytest.raises(ValueError, match="no peer"):
        plain.peer_training_error()


# ---------------------------------------------------------------------- bounds, any robot
def test_chunk_is_bounded():
    from torchrc.babbling import GoalBabbling
    from torchrc.babbling.goals import MAX_TAKE

    with pytest.raises(ValueError, match=f"chunk must be at most {MAX_TAKE}"):
        GoalBabbling(chunk=10**9, n_reservoir=20)
    gb = GoalBabbling(chunk=50, n_reservoir=20)
    with pytest.raises(ValueError, match="at most"):
        gb.babble(10**9)                 # refused at once, nothing allocated


NINE_DOF = """urdf: asimo.urdf
tips: {left: l_wrist_point, right: r_wrist_point}
active: [hip_yaw, l_shoulder_pitch, l_shoulder_roll, l_shoulder_yaw, l_elbow,
         r_shoulder_pitch, r_shoulder_roll, r_shoulder_yaw, r_elbow]
locked: {hip_z: -0.02}
workspace: {left_center: [0.3, 0.25, 0.75], right_center: [0.3, -0.25, 0.75], scale: 1.0}
"""


@pytest.mark.parametrize("learner", ["reservoir", "mlp"])
def test_babbling_runs_on_a_robot_with_another_number_of_joints(tmp_path, learner):
    """9 active joints: the noise, the learners and predict have 9 entries; what is executed is
    what the robot's own FK says (the observations are its tool tips)."""
    import torchrc.robots

    from torchrc.babbling import GoalBabbling

    (tmp_path / "asimo.urdf").write_bytes(torchrc.robots.urdf_path("asimo").read_bytes())
    (tmp_path / "robot.yaml").write_text(NINE_DOF)
    gb = GoalBabbling(learner=learner, robot=str(tmp_path / "robot.yaml"), chunk=100,
                      n_reservoir=30, mlp_hidden=(16,), total_postures=300)
    assert gb.robot.dof == 9
    for _ in range(3):
        out = gb.babble()
    assert out["q"].shape == (100, 9) and torch.isfinite(out["q"]).all()
    assert torch.allclose(out["x"], gb.robot.tool_tips(out["q"], out["offsets"]))
    q = gb.predict(torchrc.data.training_pattern()[:5], torchrc.data.TRAIN_OFFSETS["default"])
    assert q.shape == (5, 9) and torch.isfinite(q).all()
    assert set(gb.training_error()) == set(torchrc.data.TRAIN_OFFSETS)
