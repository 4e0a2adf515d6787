"""The checkpoint digest covers everything torchrc and Lightning read from the file: weights,
hyper-parameters, optimizer state, training state. Resuming needs a real, verified checkpoint."""

from __future__ import annotations

import io
import pickle
import zipfile

import lightning as L
import pytest
import torch
from torch.utils.data import DataLoader, TensorDataset

import torchrc
from torchrc.models.checkpoint import verify_checkpoint


def _trainer(epochs=1, **kw):
    return L.Trainer(max_epochs=epochs, logger=False, enable_checkpointing=False,
                     enable_progress_bar=False, enable_model_summary=False, **kw)


class _Data(L.LightningDataModule):
    def train_dataloader(self):
        g = torch.Generator().manual_seed(0)
        u, d = torch.randn(64, 12, generator=g) * 0.05, torch.randn(64, 15, generator=g) * 0.1
        return DataLoader(TensorDataset(u, d), batch_size=16)


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    from torchrc.baselines.mlp import MLPIK

    model = MLPIK(hidden=(8,), lr=1e-2, activation="silu")
    trainer = _trainer(1)
    trainer.fit(model, _Data())
    path = tmp_path_factory.mktemp("ck") / "mlp.ckpt"
    trainer.save_checkpoint(path)
    return path


def _edit_bytes(path, old: bytes, new: bytes, out):
    """Replace bytes inside the file's pickle (stored uncompressed in torch's zip)."""
    raw = path.read_bytes()
    assert raw.count(old) >= 1
    out.write_bytes(raw.replace(old, new, 1))
    return out


def test_hyperparameter_bytes_edit_is_refused(ckpt, tmp_path):
    bad = _edit_bytes(ckpt, b"silu", b"relu", tmp_path / "relu.ckpt")
    assert torch.load(bad, weights_only=True)["hyper_parameters"]["activation"] == "relu"
    with pytest.raises(ValueError, match="relu.ckpt: the checkpoint's contents"):
        torchrc.load_model(bad)
    with pytest.raises(ValueError, match="relu.ckpt"):
        verify_checkpoint(bad)


@pytest.mark.parametrize("bit", range(8))
def test_every_single_bit_flip_of_an_integer_hyperparameter_is_refused(ckpt, tmp_path, bit):
    c = torch.load(ckpt, weights_only=True)
    c["hyper_parameters"]["seed"] ^= 1 << bit
    torch.save(c, tmp_path / "flip.ckpt")
    with pytest.raises(ValueError, match="do not match the digest"):
        torchrc.load_model(tmp_path / "flip.ckpt")


def test_flipped_exponent_bit_in_an_adam_moment_fails_verify(ckpt, tmp_path):
    c = torch.load(ckpt, weights_only=True)
    state = c["optimizer_states"][0]["state"]
    m = next(iter(state.values()))["exp_avg"]
    m.view(-1).view(torch.int32)[0] ^= 1 << 28                 # an exponent bit
    torch.save(c, tmp_path / "adam.ckpt")
    with pytest.raises(ValueError, match="adam.ckpt: the checkpoint's contents"):
        verify_checkpoint(tmp_path / "adam.ckpt")


def test_generator_state_is_covered(ckpt, tmp_path):
    c = torch.load(ckpt, weights_only=True)
    c["torchrc_rng"]["loader"] = [torch.zeros(5, dtype=torch.uint8)]
    torch.save(c, tmp_path / "rng.ckpt")
    with pytest.raises(ValueError, match="rng.ckpt"):
        verify_checkpoint(tmp_path / "rng.ckpt")


def test_untouched_checkpoint_loads_and_verifies(ckpt):
    assert verify_checkpoint(ckpt) == "mlp"
    assert type(torchrc.load_model(ckpt)).__name__ == "MLPIK"


def test_weights_only_digest_of_an_older_torchrc_loads_with_a_warning(ckpt, tmp_path):
    c = torch.load(ckpt, weights_only=True)
    del c["torchrc_file_digest"]
    torch.save(c, tmp_path / "old.ckpt")
    with pytest.warns(UserWarning, match="covers the weights only"):
        torchrc.load_model(tmp_path / "old.ckpt")


def test_fit_resume_from_a_crafted_file_is_one_line(tmp_path, capsys):
    from torchrc.cli import main

    class Evil:
        def __reduce__(self):
            return (print, ("pwned",))

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("archive/data.pkl", pickle.dumps({"state_dict": Evil()}))
    for name, blob in (("crafted.ckpt", pickle.dumps(Evil())), ("zipped.ckpt", buf.getvalue())):
        (tmp_path / name).write_bytes(blob)
        rc = main(["fit", "--config", "mlp", "--trainer.max_epochs=1", "--trainer.logger=false",
                   f"--trainer.default_root_dir={tmp_path}", f"--ckpt_path={tmp_path / name}"])
        err = capsys.readouterr().err
        assert rc == 2 and "Traceback" not in err and name in err, err
        assert "pwned" not in err


def test_fit_resume_last_without_a_checkpoint_is_refused(tmp_path, capsys):
    from torchrc.cli import main

    rc = main(["fit", "--config", "mlp", "--trainer.max_epochs=1", "--trainer.logger=false",
               f"--trainer.default_root_dir={tmp_path}", "--ckpt_path=last"])
    err = capsys.readouterr().err
    assert rc == 2 and "no last checkpoint" in err and "Traceback" not in err, err
