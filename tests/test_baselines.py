"""Baselines (MLP, GRU, ESN): they learn, reload, solve what they claim, and validate inputs.

Training runs on a small synthetic, FK-consistent data set behind the ``PaperData`` interface
(mode "sequence": one batch ``(u (T, 12), d (T, 15))`` per epoch; mode "samples": shuffled
minibatches): joint trajectories ``q(t)`` are smooth closed curves inside the joint limits and
``e(t) = F(q(t), o)`` their tool tips, so u -> q is a real (if easy) inverse kinematics.
"""

from __future__ import annotations

import math

import lightning as L
import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader, TensorDataset
from torchrc.baselines.esn import ESNIK
from torchrc.baselines.mlp import MLPIK
from torchrc.baselines.rnn import RNNIK

import torchrc
from torchrc.data.inputs import as_inputs, offset_segments, split_inputs

OFFSETS = [
    [[0.05, 0.0, 0.0], [0.05, 0.0, 0.0]],
    [[0.05, 0.0, 0.0], [0.10, 0.0, 0.0]],
]


def synthetic_set(robot, n_per_offset: int = 64, seed: int = 0):
    """u (T, 12), d (T, 15) float32, T = len(OFFSETS) * n_per_offset; closed q loops per offset."""
    g = torch.Generator().manual_seed(seed)
    lo, hi = robot.lower, robot.upper
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    t = torch.arange(n_per_offset, dtype=torch.float64) / n_per_offset * 2 * math.pi
    us, ds = [], []
    for k, o in enumerate(OFFSETS):
        amp = 0.25 * half * torch.rand(15, generator=g, dtype=torch.float64)
        phase = 2 * math.pi * torch.rand(15, generator=g, dtype=torch.float64)
        freq = torch.randint(1, 3, (15,), generator=g).to(torch.float64)
        q = mid + 0.1 * k * half + amp * torch.sin(freq * t[:, None] + phase)
        o = torch.tensor(o, dtype=torch.float64)
        e = robot.tool_tips(q, o)
        us.append(as_inputs(e, o, dtype=torch.float64))
        ds.append(q)
    return torch.cat(us).float(), torch.cat(ds).float()


class SyntheticData(L.LightningDataModule):
    """Stand-in for ``torchrc.data.PaperData`` with the same batch formats."""

    def __init__(self, u, d, mode: str = "sequence", batch_size: int = 32):
        super().__init__()
        self.u, self.d, self.mode, self.batch_size = u, d, mode, batch_size

    def train_dataloader(self):
        if self.mode == "sequence":
            return DataLoader(TensorDataset(self.u[None], self.d[None]), batch_size=None)
        g = torch.Generator().manual_seed(0)
        return DataLoader(TensorDataset(self.u, self.d), batch_size=self.batch_size, shuffle=True,
                          generator=g)


class LossHistory(L.Callback):
    """Per-epoch ``train/loss`` as logged by the model."""

    def __init__(self):
        self.loss = []

    def on_train_epoch_end(self, trainer, pl_module):
        m = trainer.callback_metrics
        self.loss.append(float(m["train/loss"]))


def fit(model, data, epochs):
    hist = LossHistory()
    trainer = L.Trainer(max_epochs=epochs, enable_checkpointing=False, logger=False,
                        enable_progress_bar=False, enable_model_summary=False, callbacks=[hist],
                        accelerator="cpu", devices=1)
    trainer.fit(model, datamodule=data)
    return trainer, hist


@pytest.fixture(scope="module")
def small_set(robot):
    return synthetic_set(robot)


# ---------------------------------------------------------------------- learning
def test_mlp_learns(small_set):
    u, d = small_set
    model = MLPIK(hidden=(64, 64), lr=1e-2, lr_end=1e-3)
    trainer, hist = fit(model, SyntheticData(u, d, "samples", 32), epochs=40)
    assert hist.loss[-1] < hist.loss[0] / 20, hist.loss
    m = trainer.callback_metrics
    assert float(m["train/tool_tip_error"]) < 0.05
    # shuffled samples, yet the training set is evaluated in time order: one error per offset
    assert {k for k in m if k.startswith("train/tool_tip_error/")} == {"train/tool_tip_error/0",
                                                                       "train/tool_tip_error/1"}
    assert float(m["train/rms_joint"]) < 0.05


def test_rnn_learns(small_set):
    u, d = small_set
    model = RNNIK(hidden_size=32, window=16, batch_windows=1, lr=1e-2, lr_end=1e-3, settle_steps=5)
    trainer, hist = fit(model, SyntheticData(u, d, "sequence"), epochs=40)
    assert hist.loss[-1] < hist.loss[0] / 10, hist.loss
    assert float(trainer.callback_metrics["train/tool_tip_error"]) < 0.05


def test_esn_learns(small_set):
    u, d = small_set
    model = ESNIK(n_reservoir=100, ridge=1e-3, settle_steps=5)
    before = float(((model.predict_u(u) - d) ** 2).mean())
    trainer, hist = fit(model, SyntheticData(u, d, "sequence"), epochs=1)
    assert hist.loss[-1] < before / 100, (before, hist.loss)
    after = float(((model.predict_u(u) - d) ** 2).mean())  # closed loop
    assert after < before / 10, (before, after)
    assert np.isfinite(float(trainer.callback_metrics["train/tool_tip_error"]))
    assert trainer.global_step == 1  # the solve counts as a step, so ModelCheckpoint would save it


# ---------------------------------------------------------------------- checkpoints
@pytest.mark.parametrize("make,mode,epochs", [
    (lambda: MLPIK(hidden=(16,), lr=1e-2), "samples", 2),
    (lambda: RNNIK(hidden_size=8, window=16, settle_steps=3), "sequence", 2),
    (lambda: ESNIK(n_reservoir=30, settle_steps=3, dense_readout=True), "sequence", 1),
], ids=["mlp", "rnn", "esn"])
def test_checkpoint_roundtrip(tmp_path, small_set, make, mode, epochs):
    u, d = small_set
    model = make()
    trainer, _ = fit(model, SyntheticData(u, d, mode, 32), epochs)
    path = tmp_path / "model.ckpt"
    trainer.save_checkpoint(path)
    loaded = torchrc.load_model(path)
    assert type(loaded) is type(model) and not loaded.training
    targets, offsets = split_inputs(u[:40].double())  # float64 arrays in, float tensor out
    q1 = model.predict(targets.numpy(), offsets.numpy())
    q2 = loaded.predict(targets, offsets[0])
    assert q1.shape == (40, 15) and q1.dtype == torch.float32 and not q1.requires_grad
    torch.testing.assert_close(q1, q2, rtol=0, atol=0)
    assert model.training  # predict restores the mode
    if hasattr(model, "q_mean"):  # the normalisation travels in the checkpoint
        torch.testing.assert_close(loaded.q_mean, d.mean(0))
        std = u.std(0, unbiased=False)
        torch.testing.assert_close(loaded.u_std, torch.where(std < 1e-6, torch.ones_like(std), std))
        assert (loaded.u_std[:3] == 1).all()  # the constant left offset is not scaled


# ---------------------------------------------------------------------- ESN readout
def test_esn_readout_is_ridge_lstsq(small_set):
    u, d = small_set
    u, d = u[:50], d[:50]
    model = ESNIK(n_reservoir=20, ridge=0.3, feedback_noise=0.01, settle_steps=4)
    fit(model, SyntheticData(u, d, "sequence"), epochs=1)
    Z = model.collect_states(u, d).double().numpy()
    w = model.reservoir.w_out[0].double().numpy()
    mask = model.reservoir.mask_out[0].numpy()
    assert (w[~mask] == 0).all()
    assert mask[:, :12].all() and not mask[:, 12:27].any()  # Table I: inputs all, no output->output
    lam = 0.3
    for i in range(15):
        A = Z[:, mask[i]]
        A_aug = np.vstack([A, np.sqrt(lam) * np.eye(A.shape[1])])
        b_aug = np.concatenate([d[:, i].double().numpy(), np.zeros(A.shape[1])])
        ref = np.linalg.lstsq(A_aug, b_aug, rcond=None)[0]
        np.testing.assert_allclose(w[i, mask[i]], ref, rtol=1e-4, atol=1e-6)


def test_esn_states_follow_the_reservoir(small_set):
    """With d = the reservoir's own closed-loop outputs, teacher forcing changes nothing: the collected
    states are the reservoir's presynaptic vectors, and ridge 0 fits the outputs exactly (the weights
    themselves are not identifiable: the constant offset columns are collinear)."""
    u, _ = small_set
    model = ESNIK(n_reservoir=20, ridge=0.0, feedback_noise=0.0, settle_steps=0, input_encoding="identity")
    res = model.reservoir
    gen = torch.Generator().manual_seed(7)
    res.reset_state(1, generator=[gen])
    pre, outs = [], []
    for u_t in u:
        outs.append(res.step(u_t[None])[0])
        pre.append(res.last_step.pre[0, 0])
    q_free, pre = torch.stack(outs), torch.stack(pre)
    Z = model.collect_states(u, q_free, generator=torch.Generator().manual_seed(7))
    torch.testing.assert_close(Z, pre)
    w = model.fit_readout(Z, q_free)
    torch.testing.assert_close((Z.double() @ w.T).float(), q_free, atol=1e-5, rtol=1e-4)


# ---------------------------------------------------------------------- protocol
@pytest.mark.parametrize("model", [MLPIK(hidden=(8,)), RNNIK(hidden_size=4, settle_steps=2),
                                   ESNIK(n_reservoir=10, settle_steps=2)], ids=["mlp", "rnn", "esn"])
def test_predict_rejects_bad_inputs(model):
    ok_t, ok_o = torch.zeros(5, 2, 3), torch.zeros(2, 3)
    assert model.predict(ok_t, ok_o).shape == (5, 15)
    bad_t = ok_t.clone()
    bad_t[2, 1, 0] = float("nan")
    for targets, offsets in [(torch.zeros(5, 3), ok_o), (torch.zeros(5, 2, 4), ok_o),
                             (ok_t, torch.zeros(4, 2, 3)), (ok_t, torch.zeros(3)), (bad_t, ok_o),
                             (ok_t, torch.full((2, 3), float("inf"))), (torch.zeros(0, 2, 3), ok_o)]:
        with pytest.raises(ValueError):
            model.predict(targets, offsets)


def test_rnn_predict_is_run_recurrent():
    """predict = zero reset, settle on the first sample, one step per sample (and batched GRU agrees)."""
    model = RNNIK(hidden_size=6, settle_steps=4).eval()
    u = torch.randn(9, 12)
    q = model.predict(*split_inputs(u), clamp=False)  # the raw dynamics (random inputs)
    x = torch.cat([u[:1].expand(4, -1), u])[None]
    q_ref, _ = model(x)
    torch.testing.assert_close(q, q_ref[0, 4:])


def test_segments_split_at_offset_changes(small_set):
    u, _ = small_set
    assert offset_segments(u) == [slice(0, 64), slice(64, 128)]


@pytest.mark.parametrize("name,cls,mode", [("mlp", MLPIK, "samples"), ("rnn", RNNIK, "sequence"),
                                           ("esn", ESNIK, "sequence")])
def test_packaged_configs_build(name, cls, mode):
    """The YAML defaults instantiate through the same path as ``torchrc fit --config NAME``."""
    from torchrc.training import build

    cli = build(name, ["--trainer.callbacks=[]"],
                trainer_defaults={"logger": False, "enable_checkpointing": False})
    assert type(cli.model) is cls and cli.datamodule.mode == mode
    if name == "esn":
        assert cli.trainer.max_epochs == 1
