"""Robot descriptions shipped with torchrc (installed as ``torchrc.robots``).

Each robot lives in ``<name>/<name>.urdf``; ``KNOWN`` gives its wrist (tool-tip reference) links.
See ``README.md`` in this folder for the dimensions and conventions.
"""

from importlib import resources
from pathlib import Path

#: name -> (left wrist link, right wrist link)
KNOWN = {"asimo": ("l_wrist_point", "r_wrist_point")}


def urdf_path(name: str) -> Path:
    """Path of a shipped robot's URDF; ``KeyError`` naming the known robots otherwise."""
    if name not in KNOWN:
        raise KeyError(f"unknown robot '{name}'; shipped robots are {sorted(KNOWN)} "
                       "(or pass a path to a .urdf file)")
    return Path(str(resources.files(__name__).joinpath(name, f"{name}.urdf")))
