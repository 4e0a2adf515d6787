"""Intra-op threads: every training / evaluation command runs with the configured count."""

import pytest
import torch

from torchrc import cli
from torchrc.threads import ENV, intra_op_threads, threads_scope


@pytest.fixture
def two_threads(monkeypatch):
    """torch at 2 intra-op threads (as on a fresh 2-core machine); restored afterwards."""
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    monkeypatch.delenv(ENV, raising=False)
    yield
    torch.set_num_threads(before)


def test_resolution_order(monkeypatch):
    monkeypatch.delenv(ENV, raising=False)
    assert intra_op_threads() == 1
    monkeypatch.setenv(ENV, "3")
    assert intra_op_threads() == 3
    assert intra_op_threads(2) == 2            # the flag wins over the environment
    assert intra_op_threads(0) == 0
    for bad in ("x", "-1", "1.5"):
        monkeypatch.setenv(ENV, bad)
        with pytest.raises(ValueError, match=ENV):
            intra_op_threads()
    with pytest.raises(ValueError, match="threads"):
        intra_op_threads(-2)


def test_scope_sets_and_restores(two_threads):
    with threads_scope() as n:
        assert n == 1 and torch.get_num_threads() == 1
    assert torch.get_num_threads() == 2
    with threads_scope(0):                     # 0: torch's own setting is kept
        assert torch.get_num_threads() == 2


def _fake_result():
    return {"rows": [], "timings": {}, "models": [], "wall_s": 0.0, "out": None}


@pytest.mark.parametrize("extra, env, expected", [([], None, 1), (["--threads", "2"], None, 2),
                                                  ([], "2", 2)])
def test_reproduce_trains_with_the_configured_threads(two_threads, monkeypatch, tmp_path, extra,
                                                      env, expected):
    import torchrc.paper.reproduce as rp

    seen = []

    def fake_run(*args, **kwargs):          # where the training happens
        seen.append(torch.get_num_threads())
        return _fake_result()

    monkeypatch.setattr(rp, "_reproduce", fake_run)
    if env is not None:
        monkeypatch.setenv(ENV, env)
    torch.set_num_threads(3)
    assert cli.main(["reproduce", "--quick", "--out", str(tmp_path / "o"), *extra]) == 0
    assert seen == [expected]
    assert torch.get_num_threads() == 3        # restored after the command


def test_fit_trains_with_one_thread(two_threads, monkeypatch):
    import torchrc.training as tr

    seen = []
    monkeypatch.setattr(tr, "run_cli", lambda args: seen.append((torch.get_num_threads(), args)))
    assert cli.main(["fit", "--config", "mlp", "--threads", "1", "--trainer.max_epochs", "1"]) == 0
    assert cli.main(["fit", "--config=mlp", "--threads=2"]) == 0
    assert cli.main(["fit", "--config", "mlp"]) == 0
    assert [s[0] for s in seen] == [1, 2, 1]
    assert seen[0][1] == ["fit", "--config", "mlp", "--trainer.max_epochs", "1"]


def test_sweep_evaluates_with_one_thread(two_threads, monkeypatch, tmp_path):
    seen = []
    monkeypatch.setattr(cli, "_sweep_run", lambda args: seen.append(torch.get_num_threads()))
    assert cli.main(["sweep", "--ckpt", str(tmp_path / "x.ckpt")]) == 0
    assert seen == [1]
