"""Per-robot presets (torchrc/configs/presets/<robot>/<config>.yaml) and the provenance of the
packaged defaults: what reproduce picks for each robot, and what each shipped file records."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from torchrc.configs.presets import PRESET_DIR, preset_path, resolve
from torchrc.errors import SearchSpaceError
from torchrc.paper.reproduce import MODELS, _config_for
from torchrc.robot.description import shipped_robots
from torchrc.training import CONFIG_DIR, known_configs

REPO = Path(__file__).resolve().parents[1]
PRESETS = sorted(PRESET_DIR.glob("*/*.yaml"))
SPACES = REPO / "torchrc" / "configs" / "search" / "presets"


def _flat(d, prefix=""):
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flat(v, key + "."))
        elif isinstance(v, list) and v and not isinstance(v[0], (dict, list)):
            out.update({f"{key}.{i}": x for i, x in enumerate(v)})
        else:
            out[key] = v
    return out


def test_the_default_robot_trains_the_packaged_configs():
    said = []
    for name in MODELS:
        assert _config_for(name, "asimo", said.append) == MODELS[name]
    assert said == [] and not (PRESET_DIR / "asimo").exists()
    assert "presets" not in known_configs()


def test_a_path_or_an_unknown_robot_has_no_preset():
    assert preset_path("reservoir", "../talos") is None
    assert preset_path("../reservoir", "talos") is None
    assert preset_path("reservoir", "no-such-robot") is None
    assert resolve("reservoir", "no-such-robot") == "reservoir"


def test_presets_ship_for_every_real_robot():
    robots = {p.parent.name for p in PRESETS}
    assert robots == set(shipped_robots()) - {"asimo"}
    assert {p.stem for p in PRESETS if p.parent.name == "talos"} >= {"reservoir", "mlp"}


@pytest.mark.parametrize("path", PRESETS, ids=lambda p: f"{p.parent.name}-{p.stem}")
def test_a_preset_is_its_config_with_searched_values_for_its_robot(path):
    robot, config = path.parent.name, path.stem
    assert robot in shipped_robots() and config in known_configs()
    assert _config_for(config, robot, lambda *a: None) == str(path)
    text = path.read_text()
    # it names the study that produced it and the command that rebuilds that study
    assert f"study 'preset-{config}-{robot}'" in text
    assert re.search(rf"scripts/tune_presets\.py --robots {robot} --configs {config} ", text)
    preset = _flat(yaml.safe_load(text))
    base = _flat(yaml.safe_load((CONFIG_DIR / f"{config}.yaml").read_text()))
    space = yaml.safe_load((SPACES / f"{config}.yaml").read_text())["params"]
    changed = {k for k in set(preset) | set(base) if preset.get(k) != base.get(k)}
    robot_keys = {"model.init_args.robot", "data.init_args.robot"}
    assert changed - robot_keys <= set(space) | {k for k in changed if k.startswith(
        tuple(f"{p}." for p in space))}, changed
    assert preset["model.init_args.robot"] == robot
    for key, spec in space.items():
        if spec["type"] != "categorical" and key in preset:
            assert spec["low"] <= preset[key] <= spec["high"], key


PROVENANCE = ["reservoir", "mlp", "rnn", "esn"]


@pytest.mark.parametrize("config", PROVENANCE)
def test_each_shipped_default_names_the_study_that_produced_it(config):
    head = [ln for ln in (CONFIG_DIR / f"{config}.yaml").read_text().splitlines()
            if ln.startswith("#")]
    text = "\n".join(head)
    assert f"# Provenance: study 'default-{config}' in sqlite:///" in text
    cmd = re.search(r"#   (torchrc tune .*)", text).group(1).split()
    assert cmd[:4] == ["torchrc", "tune", "--config", config]
    assert "--enqueue-default" in cmd and "--seed" in cmd and "--serial" in cmd
    assert f"default-{config}" in cmd
    assert re.search(r"trial #0 is these defaults: hold-out \d+\.\d+ mm", text)


# ------------------------------------------------------------------ fit / tune --robot
def test_fit_with_a_robot_starts_from_its_preset():
    from torchrc.configs.presets import fit_args

    talos = str(preset_path("reservoir", "talos"))
    args, note = fit_args(["--config", "reservoir", "--robot", "talos", "--trainer.max_epochs", "1"])
    assert args == ["--config", talos, "--trainer.max_epochs", "1",
                    "--model.init_args.robot", "talos"]
    assert "talos preset talos/reservoir.yaml" in note
    args, note = fit_args(["--config=mlp", "--model.init_args.robot=icub"])
    assert args == [f"--config={preset_path('mlp', 'icub')}", "--model.init_args.robot=icub"]
    # no preset: asimo, a robot.yaml, a config path, a config without presets, --no-preset
    for argv in (["--config", "reservoir", "--robot", "asimo"],
                 ["--config", "reservoir", "--robot", "my/robot.yaml"],
                 ["--config", "my.yaml", "--robot", "talos"],
                 ["--config", "rnn", "--robot", "talos"],
                 ["--config", "reservoir", "--robot", "talos", "--no-preset"]):
        args, note = fit_args(argv)
        assert note is None and args[:2] == argv[:2] and "--no-preset" not in args
        assert args[-2:] == ["--model.init_args.robot", argv[3]]
    # a flag without a value does not swallow --robot
    args, _ = fit_args(["--config", "reservoir", "--print_config", "--robot", "talos"])
    assert args[1] == talos and args[-1] == "talos"
    with pytest.raises(ValueError, match="--robot needs"):
        fit_args(["--config", "reservoir", "--robot"])


def test_torchrc_fit_robot_trains_the_preset_values(capsys):
    from torchrc.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["fit", "--config", "mlp", "--robot", "talos", "--print_config"])
    assert exc.value.code in (0, None)
    out = capsys.readouterr()
    printed = yaml.safe_load(out.out)
    preset = yaml.safe_load(preset_path("mlp", "talos").read_text())
    assert printed["model"]["init_args"]["lr"] == preset["model"]["init_args"]["lr"]
    assert printed["model"]["init_args"]["hidden"] == preset["model"]["init_args"]["hidden"]
    assert printed["data"]["init_args"]["robot"] == "talos"
    assert "talos preset talos/mlp.yaml" in out.err


def test_tune_with_a_robot_starts_from_its_preset():
    from torchrc.distributed.study import _base_name, start_config

    assert start_config("reservoir", "talos") == str(preset_path("reservoir", "talos"))
    assert start_config("reservoir", "talos", preset=False) == "reservoir"
    assert start_config("reservoir", "asimo") == "reservoir"
    assert _base_name(start_config("mlp", "g1")) == "presets/g1/mlp"
    assert _base_name("mlp") == "mlp"


def test_tune_presets_copies_the_space_with_only_its_seeds_or_pruner_changed(tmp_path):
    import importlib.util

    from torchrc.distributed.space import load_space

    spec = importlib.util.spec_from_file_location("tune_presets",
                                                  REPO / "scripts" / "tune_presets.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.space_file("reservoir", None, tmp_path) == SPACES / "reservoir.yaml"
    path = mod.space_file("reservoir", 5, tmp_path)
    assert path == tmp_path / "spaces" / "reservoir.yaml"
    new, old = (yaml.safe_load(p.read_text()) for p in (path, SPACES / "reservoir.yaml"))
    assert new.pop("seeds") == [0, 1, 2, 3, 4] and new == {k: v for k, v in old.items()
                                                           if k != "seeds"}
    assert tuple(load_space("reservoir", path).seeds) == (0, 1, 2, 3, 4)
    with pytest.raises(SystemExit, match="at least one seed"):
        mod.space_file("reservoir", 0, tmp_path)
    path = mod.space_file("reservoir", None, tmp_path, prune=False)
    new = yaml.safe_load(path.read_text())
    assert new.pop("pruner") == {"n_warmup_steps": mod.NO_PRUNE}
    assert new == {k: v for k, v in old.items() if k != "pruner"}
    assert (load_space("reservoir", path).digest()
            == load_space("reservoir", SPACES / "reservoir.yaml").digest())
    path = mod.space_file("reservoir", None, tmp_path, objective="extrapolate;caps=up,out")
    new = yaml.safe_load(path.read_text())
    assert new.pop("objective") == "extrapolate;caps=up,out"
    assert new == {k: v for k, v in old.items() if k != "objective"}
    assert str(load_space("reservoir", path).objective) == "extrapolate;caps=up,out"
    with pytest.raises(SearchSpaceError, match="--objective: unknown option 'capz=1'"):
        mod.space_file("reservoir", None, tmp_path, objective="extrapolate;capz=1")
