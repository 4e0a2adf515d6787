"""Per-robot presets (torchrc/configs/presets/<robot>/<config>.yaml) and the provenance of the
packaged defaults: what reproduce picks for each robot, and what each shipped file records."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from torchrc.configs.presets import PRESET_DIR, preset_path, resolve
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
