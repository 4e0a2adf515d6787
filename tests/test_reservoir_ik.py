"""ReservoirIK under lightning.Trainer: trains, logs, checkpoints, reloads identically."""

import lightning as L
import pytest
import torch
from torch.utils.data import DataLoader

import torchrc
from torchrc.data.inputs import offset_segments
from torchrc.models.reservoir_ik import ReservoirIK


class _Seq(L.LightningDataModule):
    """A small synthetic training sequence: 2 offsets x 64 samples of a smooth map."""

    def __init__(self):
        super().__init__()
        t = torch.linspace(0, 2 * torch.pi, 65)[:-1]
        u = []
        for ox in (0.05, 0.10):
            o = torch.tensor([0.05, 0, 0, ox, 0, 0]).expand(64, 6)
            e = torch.stack([0.3 + 0 * t, 0.25 + 0.1 * torch.cos(t), 0.75 + 0.1 * torch.sin(t),
                             0.3 + 0 * t, -0.25 + 0.1 * torch.cos(2 * t),
                             0.75 + 0.1 * torch.sin(2 * t)], -1)
            u.append(torch.cat([o, e], -1))
        self.u = torch.cat(u)
        W = torch.randn(12, 15, generator=torch.Generator().manual_seed(0)) * 0.5
        self.d = torch.tanh(self.u @ W)

    def train_dataloader(self):
        return DataLoader([(self.u, self.d)], batch_size=None)


def _fit(model, epochs, tmp_path=None):
    trainer = L.Trainer(max_epochs=epochs, logger=False, enable_checkpointing=False,
                        enable_progress_bar=False, enable_model_summary=False,
                        default_root_dir=tmp_path)
    trainer.fit(model, _Seq())
    return trainer


def test_segments():
    u = torch.zeros(10, 12)
    u[4:, 3] = 1.0
    assert offset_segments(u) == [slice(0, 4), slice(4, 10)]


def test_training_lowers_error_and_checkpoint_round_trip(tmp_path):
    model = ReservoirIK(n_reservoir=60, seed=3, eval_every=1, input_encoding="standard")
    dm = _Seq()
    before = float(torch.sqrt(((model.reservoir(dm.u[:, None])[:, 0] - dm.d) ** 2).mean()))
    trainer = _fit(model, 6, tmp_path)
    assert trainer.global_step == 6  # one counted step per epoch: checkpoint callbacks work
    rms = float(trainer.callback_metrics["train/rms_joint"])
    assert rms < before / 3
    assert torch.isfinite(trainer.callback_metrics["train/tool_tip_error"])
    path = tmp_path / "reservoir.ckpt"
    trainer.save_checkpoint(path)
    loaded = torchrc.load_model(path)
    assert isinstance(loaded, ReservoirIK)
    targets = dm.u[:64, 6:].reshape(-1, 2, 3)
    offsets = dm.u[0, :6].reshape(2, 3)
    torch.testing.assert_close(loaded.predict(targets, offsets), model.predict(targets, offsets),
                               rtol=0, atol=0)


def test_bad_settings():
    with pytest.raises(ValueError, match="input_encoding"):
        ReservoirIK(input_encoding="minmax")
    model = ReservoirIK(n_reservoir=20, bpdc_lr=None, ip_lr=None)
    with pytest.raises(ValueError, match="nothing to train"):
        _fit(model, 1)


def test_load_model_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="checkpoint not found"):
        torchrc.load_model(tmp_path / "nope.ckpt")
    bad = tmp_path / "bad.ckpt"
    torch.save({"state_dict": {}}, bad)
    with pytest.raises(ValueError, match="not a torchrc model checkpoint"):
        torchrc.load_model(bad)


def test_checkpoint_records_kind_and_old_class_paths_load(tmp_path):
    """The kind is recorded; checkpoints written before the renovation (class path only, at the old
    module) still load through the registry's aliases; other class paths are refused."""
    from torchrc.models import CLASS_KEY, KIND_KEY, kind_of, model_class

    model = ReservoirIK(n_reservoir=20, seed=1)
    trainer = _fit(model, 1, tmp_path)
    path = tmp_path / "new.ckpt"
    trainer.save_checkpoint(path)
    ckpt = torch.load(path, weights_only=False)
    assert ckpt[KIND_KEY] == "reservoir" == kind_of(model)
    assert ckpt[CLASS_KEY] == "torchrc.models.reservoir_ik:ReservoirIK"
    assert model_class("reservoir") is ReservoirIK
    targets = _Seq().u[:16, 6:].reshape(-1, 2, 3)
    offsets = _Seq().u[0, :6].reshape(2, 3)
    for old in ("torchrc.reservoir_ik:ReservoirIK", "torchrc.models.reservoir_ik:ReservoirIK"):
        del ckpt[KIND_KEY]
        ckpt.pop("torchrc_file_digest", None)   # old checkpoints had the weights digest only
        ckpt[CLASS_KEY] = old
        # what LightningCLI (torchrc fit / reproduce) records; the old module no longer exists
        ckpt["hyper_parameters"].update(_class_path=old.replace(":", "."),
                                        _instantiator="lightning.pytorch.cli.instantiate_module")
        torch.save(ckpt, tmp_path / "old.ckpt")
        loaded = torchrc.load_model(tmp_path / "old.ckpt")
        assert type(loaded) is ReservoirIK
        torch.testing.assert_close(loaded.predict(targets, offsets), model.predict(targets, offsets),
                                   rtol=0, atol=0)
        ckpt[KIND_KEY] = "reservoir"
    del ckpt[KIND_KEY]
    ckpt[CLASS_KEY] = "os:system"
    torch.save(ckpt, tmp_path / "evil.ckpt")
    with pytest.raises(ValueError, match="not a torchrc model kind"):
        torchrc.load_model(tmp_path / "evil.ckpt")
    ckpt[KIND_KEY] = "nope"
    torch.save(ckpt, tmp_path / "nokind.ckpt")
    with pytest.raises(ValueError, match="unknown model kind 'nope'"):
        torchrc.load_model(tmp_path / "nokind.ckpt")
