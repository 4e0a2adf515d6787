"""The command line: fit through LightningCLI for every shipped config, sweep, reproduce --quick,
and clear one-line errors for bad input."""

import pytest
import torch

import torchrc
from torchrc.cli import main
from torchrc.training import known_configs

TINY = {
    "reservoir": ["--model.init_args.n_reservoir", "30", "--model.init_args.learn_cycles", "1",
                  "--trainer.max_epochs", "1"],
    "reservoir-paper": ["--model.init_args.n_reservoir", "30", "--model.init_args.learn_cycles",
                        "1", "--trainer.max_epochs", "1"],
    "esn": ["--model.init_args.n_reservoir", "30"],
    "mlp": ["--trainer.max_epochs", "1", "--model.init_args.hidden", "[16]"],
    "rnn": ["--trainer.max_epochs", "1", "--model.init_args.hidden_size", "8"],
    "babbling": ["--trainer.max_epochs", "1", "--data.init_args.chunks_per_epoch", "2",
                 "--model.init_args.chunk", "50", "--model.init_args.n_reservoir", "30"],
}


def test_every_packaged_config_is_covered():
    assert set(known_configs()) == set(TINY)


@pytest.mark.parametrize("name", sorted(TINY))
def test_fit_each_config(name, tmp_path):
    main(["fit", "--config", name, "--trainer.default_root_dir", str(tmp_path),
          "--trainer.enable_progress_bar", "false", *TINY[name]])
    ckpts = list(tmp_path.rglob(f"{name}-*.ckpt"))
    assert len(ckpts) == 1, list(tmp_path.rglob("*"))
    model = torchrc.load_model(ckpts[0])
    targets = torchrc.data.circle(0.1, n=8)
    q = model.predict(targets, torchrc.data.TRAIN_OFFSETS["x-off"])
    assert q.shape == (8, 15) and torch.isfinite(q).all()
    torch.testing.assert_close(model.predict(targets, torchrc.data.TRAIN_OFFSETS["x-off"]), q)


def test_fit_with_a_model_seed_seeds_the_data_too(tmp_path):
    # `torchrc fit --config reservoir --model.init_args.seed 1` (the config's own example) used to
    # fail in Lightning's hparams merge: the data module kept seed 0
    main(["fit", "--config", "reservoir", "--trainer.default_root_dir", str(tmp_path),
          "--trainer.enable_progress_bar", "false", "--model.init_args.seed", "1",
          *TINY["reservoir"]])
    ckpt = next(tmp_path.rglob("reservoir-*.ckpt"))
    hp = torch.load(ckpt, weights_only=True)
    assert hp["hyper_parameters"]["seed"] == 1 and hp["datamodule_hyper_parameters"]["seed"] == 1
    from torchrc.training import build

    with pytest.raises(ValueError, match="model seed 1 and data seed 2 differ"):
        build("reservoir", ["--model.init_args.seed", "1", "--data.init_args.seed", "2"])


def test_fit_resume_checks_the_checkpoint(tmp_path, capsys):
    # `torchrc fit --ckpt_path` used to hand the file to Lightning unchecked: an edited checkpoint
    # (weights not matching their digest) resumed silently as another network
    args = ["fit", "--config", "mlp", "--trainer.enable_progress_bar", "false", *TINY["mlp"]]
    main([*args, "--trainer.default_root_dir", str(tmp_path / "a")])
    ckpt_path = next((tmp_path / "a").rglob("mlp-*.ckpt"))
    ckpt = torch.load(ckpt_path, weights_only=True)
    name = next(k for k, v in ckpt["state_dict"].items() if v.is_floating_point())
    ckpt["state_dict"][name].view(-1)[0] += 1e-3
    bad = tmp_path / "edited.ckpt"
    torch.save(ckpt, bad)
    capsys.readouterr()
    rc = main([*args, "--trainer.default_root_dir", str(tmp_path / "b"), "--trainer.max_epochs",
               "2", "--ckpt_path", str(bad)])
    assert rc == 2
    assert "edited.ckpt: the weights do not match the digest" in capsys.readouterr().err
    assert not list((tmp_path / "b").rglob("*.ckpt"))          # nothing was trained from it
    # the intact file resumes
    assert main([*args, "--trainer.default_root_dir", str(tmp_path / "c"), "--trainer.max_epochs",
                 "2", "--ckpt_path", str(ckpt_path)]) == 0
    assert list((tmp_path / "c").rglob("mlp-*.ckpt"))


def test_fit_rejects_bad_key(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["fit", "--config", "mlp", "--model.init_args.hiddn", "3"])
    assert "hiddn" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["reproduce", "--models", "reservoir,nope"], "unknown model(s) ['nope']"),
    (["reproduce", "--seeds", "0"], "--seeds must be a positive integer"),
    (["sweep", "--ckpt", "/nonexistent/x.ckpt"], "checkpoint not found"),
    (["fit", "--config", "nonexistent"], "unknown config 'nonexistent'"),
    (["demo", "--robot", "nao"], "unknown robot 'nao'"),
    (["frobnicate"], "unknown command 'frobnicate'"),
])
def test_clear_errors(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_unwritable_output(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["reproduce", "--quick", "--out", str(blocker / "sub"), "--models", "mlp"]) == 2
    assert "not writable" in capsys.readouterr().err


def test_reproduce_quick_end_to_end(tmp_path):
    out = tmp_path / "run"
    assert main(["reproduce", "--quick", "--seeds", "2", "--out", str(out), "--no-progress",
                 "--models", "reservoir,mlp"]) == 0
    report = (out / "report.md").read_text()
    for part in ("Comparison of models", "Fig. 5", "Held-out validation", "reservoir-ensemble",
                 "Closed loop", "`no model`"):
        assert part in report
    header = (out / "refinement.csv").read_text().splitlines()[0].split(",")
    assert {"steps", "error", "max_error"} <= set(header)
    # the closed-loop section also carries feedback-error learning and the speed table
    for part in ("Feedback-error learning", "reservoir, RLS + prior", "figures/adaptation.png",
                 "### Speed", "cold solve"):
        assert part in report, part
    adapt = (out / "adaptation.csv").read_text().splitlines()
    assert len(adapt) == 1 + 2 * 2 and adapt[0].startswith("rule,case,ff_rev1")
    assert (out / "figures" / "adaptation.png").stat().st_size > 10_000
    assert list((out / "tb" / "adapt").glob("*/events.out.tfevents.*"))
    for fig in ("fig2a_controller_offsets", "fig2b_controller_line", "fig4_training_pattern",
                "fig5_top_trajectories", "fig5_bottom", "fig6a_network_offsets",
                "fig6b_network_line", "fig7_top_circle_ytest", "fig7_bottom", "comparison"):
        assert (out / "figures" / f"{fig}.png").stat().st_size > 10_000, fig
        assert f"figures/{fig}.png" in report
    for name in ("reservoir-seed0", "reservoir-seed1", "mlp-seed0", "mlp-seed1"):
        assert (out / "checkpoints" / f"{name}.ckpt").is_file()
    rows = (out / "rows.csv").read_text().splitlines()
    assert rows[0].startswith("model,sweep,parameter,offset,seed,error")
    assert not any(",nan" in r for r in rows[1:])
    assert list((out / "tb" / "reservoir" / "seed0").glob("events.out.tfevents.*"))
    # the manifest records every output with its digest, hparams.yaml (claimed before Lightning
    # would write it) and the streamed event files included; nothing else
    import json

    from torchrc.paper.outputs import MANIFEST
    files = json.loads((out / MANIFEST).read_text())["files"]
    for rel in ("report.md", "rows.csv", "checkpoints/mlp-seed1.ckpt",
                "tb/reservoir/seed0/hparams.yaml", "tb/mlp/seed1/hparams.yaml",
                "figures/fig7_bottom.png", "adaptation.csv"):
        assert rel in files and len(files[rel]["sha256"]) == 64, rel
    assert any("/events.out.tfevents." in rel for rel in files)
    # the saved checkpoint sweeps like the in-memory model did
    assert main(["sweep", "--ckpt", str(out / "checkpoints" / "mlp-seed0.ckpt"),
                 "--out", str(tmp_path / "sw")]) == 0
    assert (tmp_path / "sw" / "rows.csv").is_file()


def test_ablation_table(tmp_path, monkeypatch):
    from torchrc.paper import ablation

    # one cheap variant: the default preset trained 2 epochs
    monkeypatch.setitem(ablation.VARIANTS, "tiny", ("reservoir", ["--trainer.max_epochs", "2"],
                                                    "default, 2 epochs"))
    text = ablation.run(tmp_path, seeds=1, names=["tiny"], echo=lambda *a: None)
    assert "| tiny | default, 2 epochs |" in text
    assert (tmp_path / "ablation.md").read_text() == text
    assert "nan" not in text.split("| tiny |")[1]
    with pytest.raises(KeyError, match="unknown ablation variant"):
        ablation.run(tmp_path, seeds=1, names=["nope"])


def test_summaries_select_the_grid_points_of_both_old_tolerances():
    """The summaries are defined once (torchrc.eval.summaries); the two tolerances used before
    (``p <= 0.15 + 1e-9`` in the report, ``p <= 0.151`` in the ablation) pick the same grid points."""
    from torchrc.eval import summaries as sm
    from torchrc.eval.sweeps import SPATIAL_RADII, TOOL_LENGTHS

    assert [r for r in SPATIAL_RADII if sm.SPATIAL_LE_15.params(r)] == \
        [r for r in SPATIAL_RADII if r <= 0.151] == [0.02, 0.04, 0.06, 0.08, 0.10, 0.12, 0.14]
    assert [x for x in TOOL_LENGTHS if sm.TOOL_LE_10.params(x)] == \
        [x for x in TOOL_LENGTHS if x <= 0.101] == [round(0.01 * k, 2) for k in range(11)]
    assert [r for r in SPATIAL_RADII if sm.SPATIAL_20.params(r)] == [0.20]
    assert [x for x in TOOL_LENGTHS if sm.TOOL_15.params(x)] == [0.15]
    rows = [{"model": "m", "sweep": s, "parameter": 0.0, "offset": o, "seed": k, "error": e}
            for k in (0, 1) for s, e in (("test-circle", 1.0), ("test-line", 2.0),
                                         ("test-static", 3.0)) for o in ("a", "b")]
    assert sm.TESTS.stat(rows, "m")[:1] == (2.0,)
    # worst() groups by (parameter, offset), so the pooled test sweeps' "worst point" is the worst
    # offset's mean over circle, line and static (unchanged behaviour of the report and ablation)
    assert sm.TESTS.worst(rows, "m") == 2.0 and sm.TEST_STATIC.worst(rows, "m") == 3.0
