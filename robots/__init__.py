"""Robot descriptions shipped with torchrc (installed as ``torchrc.robots``).

Each robot lives in ``<name>/robot.yaml`` (its description: ``torchrc.robot.description``), with
its URDF beside it or in an installed package (Talos, iCub, G1: ``pip install 'torchrc[robots]'``).
``KNOWN`` gives the ASIMO-like robot's wrist links (kept for old callers). See ``README.md``.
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
