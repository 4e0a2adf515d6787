"""Per-robot presets: ``presets/<robot>/<config>.yaml``, a packaged config tuned for one robot.

``torchrc reproduce --robot talos`` trains ``presets/talos/reservoir.yaml`` where it exists and
the packaged ``reservoir.yaml`` otherwise (:func:`resolve`). Each preset's header names the study
that produced it and the command that rebuilds that study (``scripts/tune_presets.py``). The
default robot (asimo) has no presets: its configs are the packaged ones.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["PRESET_DIR", "preset_path", "resolve"]

#: the folder of the per-robot presets
PRESET_DIR = Path(__file__).parent


def preset_path(config: str, robot: str) -> Path | None:
    """The preset of packaged config ``config`` for shipped robot ``robot``, or None."""
    name, rob = str(config), str(robot)
    if "/" in name or "/" in rob or name.startswith(".") or rob.startswith("."):
        return None   # a path, not a packaged name: no preset
    path = PRESET_DIR / rob / f"{name}.yaml"
    return path if path.is_file() else None


def resolve(config: str, robot: str) -> str:
    """``config`` itself, or the path of its preset for ``robot`` where one ships."""
    path = preset_path(config, robot)
    return str(path) if path is not None else str(config)
