"""A light import: the user-facing packages load no training stack (Lightning, TensorBoard,
matplotlib) until the code that trains, logs or draws runs. Each import is checked in a fresh
interpreter, so modules loaded by other tests cannot hide a regression."""

import json
import subprocess
import sys

import pytest

HEAVY = ["lightning", "pytorch_lightning", "lightning_fabric", "tensorboard",
         "torch.utils.tensorboard", "matplotlib", "jsonargparse", "ray", "optuna", "viser"]
#: Loaded only by the code that needs them: reading a URDF (pytorch_kinematics, whose package
#: imports matplotlib; the XML parser), a fast-route solve (scipy's LAPACK), a numba kernel.
ON_USE = ["pytorch_kinematics", "xml.etree.ElementTree", "scipy", "numba"]
LIGHT = ["torchrc", "torchrc.robot", "torchrc.reservoir", "torchrc.optim", "torchrc.hybrid",
         "torchrc.data", "torchrc.errors"]


def _loaded_after(code: str) -> list[str]:
    probe = f"{code}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.splitlines()[-1])


@pytest.mark.parametrize("module", LIGHT)
def test_import_leaves_the_training_stack_out(module):
    loaded = set(_loaded_after(f"import {module}"))
    assert module in loaded
    assert not loaded & set(HEAVY), f"import {module} loaded {sorted(loaded & set(HEAVY))}"
    assert not loaded & set(ON_USE), f"import {module} loaded {sorted(loaded & set(ON_USE))}"


def test_a_submodule_of_data_loads_only_itself():
    # torchrc.hybrid needs torchrc.data.inputs; the package's other names (the controller's
    # ground truth, the patterns, the cache, the DataModule) load on first use
    loaded = {m for m in _loaded_after("import torchrc.data.inputs") if m.startswith("torchrc")}
    assert loaded == {"torchrc", "torchrc.version", "torchrc.types", "torchrc.data",
                      "torchrc.data.inputs"}   # torchrc.types: annotation aliases only
    code = ("import torchrc.data as D\nassert D.TRAIN_OFFSETS and D.circle and D.PaperData\n"
            "assert D.inputs.as_inputs and D.cache.cached")
    assert "torchrc.data.module" in _loaded_after(code)


def test_top_level_names_resolve_lazily():
    import torchrc

    for name in torchrc.__all__:
        assert getattr(torchrc, name) is not None, name
    assert torchrc.Reservoir is __import__("torchrc.reservoir", fromlist=["Reservoir"]).Reservoir
    assert torchrc.errors.TorchrcError.__module__ == "torchrc.errors"
    assert set(torchrc.__all__) <= set(dir(torchrc))
    with pytest.raises(AttributeError, match="no_such_name"):
        torchrc.no_such_name  # noqa: B018


def test_using_the_kinematics_and_a_reservoir_still_needs_no_lightning():
    code = ("import torch, torchrc\n"
            "robot = torchrc.load_robot('asimo')\n"
            "robot.tool_tips(torch.zeros(1, 15, dtype=torch.float64), torch.zeros(2, 3))\n"
            "torchrc.Reservoir(2, 1, 20, seed=0)\n"
            "torchrc.HybridIK(None, robot)\n")
    loaded = set(_loaded_after(code))
    assert not loaded & {"lightning", "pytorch_lightning", "tensorboard", "torch.utils.tensorboard"}


def test_version_is_the_package_metadata():
    from importlib import metadata

    import torchrc

    assert torchrc.__version__ == metadata.version("torchrc")
