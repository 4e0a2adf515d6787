"""Per-robot presets: ``presets/<robot>/<config>.yaml``, a packaged config tuned for one robot.

``torchrc reproduce --robot talos``, ``torchrc fit --config reservoir --robot talos`` and
``torchrc tune --config reservoir --robot talos`` start from ``presets/talos/reservoir.yaml`` where
it exists and from the packaged ``reservoir.yaml`` otherwise (``resolve``; ``--no-preset``
keeps the packaged one). Each preset's header names the study that produced it and the command
that rebuilds that study (``scripts/tune_presets.py``). The default robot (asimo) has no presets:
its configs are the packaged ones.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["PRESET_DIR", "preset_path", "resolve", "fit_args"]

#: the folder of the per-robot presets
PRESET_DIR = Path(__file__).parent

_ROBOT_KEYS = ("--model.init_args.robot", "--data.init_args.robot")


def preset_path(config: str, robot: str) -> Path | None:
    """The preset of a packaged config for a shipped robot.

    Parameters
    ----------
    config : str
        A packaged config name (``"reservoir"``); a path has no preset.
    robot : str
        A shipped robot name; a path has no preset.

    Returns
    -------
    Path or None
        ``PRESET_DIR/<robot>/<config>.yaml`` if it ships, else None.
    """
    name, rob = str(config), str(robot)
    if "/" in name or "/" in rob or name.startswith(".") or rob.startswith("."):
        return None   # a path, not a packaged name: no preset
    path = PRESET_DIR / rob / f"{name}.yaml"
    return path if path.is_file() else None


def resolve(config: str, robot: str) -> str:
    """``config`` itself, or the path of its preset for ``robot`` where one ships.

    Parameters
    ----------
    config : str
        Packaged config name or YAML path.
    robot : str
        Robot name or path.

    Returns
    -------
    str
    """
    path = preset_path(config, robot)
    return str(path) if path is not None else str(config)


def _value(args: list[str], i: int) -> tuple[str | None, str | None, int]:
    """(key, value, items consumed) of ``args[i]`` as ``--key value`` or ``--key=value``."""
    a = args[i]
    if a.startswith("--") and "=" in a:
        key, value = a.split("=", 1)
        return key, value, 1
    if a.startswith("--") and i + 1 < len(args) and not args[i + 1].startswith("--"):
        return a, args[i + 1], 2
    return None, None, 1


def fit_args(args: list[str]) -> tuple[list[str], str | None]:
    """``torchrc fit`` arguments with the robot's preset in place of a packaged ``--config``.

    ``--robot X`` is short for ``--model.init_args.robot X`` (appended last, so it wins over the
    config's robot); with a robot given either way, a packaged ``--config NAME`` becomes that
    robot's preset where one ships; ``--no-preset`` keeps the packaged config.

    Parameters
    ----------
    args : list of str
        The arguments after ``torchrc fit``.

    Returns
    -------
    tuple
        ``(args, message)``: the rewritten arguments and a line naming the preset (None when no
        preset was substituted).

    Raises
    ------
    ValueError
        ``--robot`` without a value.
    """
    out, robot, no_preset, config_at = [], None, False, None
    i = 0
    while i < len(args):
        a = args[i]
        if a == "--no-preset":
            no_preset, i = True, i + 1
            continue
        key, value, used = _value(args, i)
        if a == "--robot" and key is None:
            raise ValueError("torchrc fit: --robot needs a robot name")
        if key == "--robot":
            if value is None:
                raise ValueError("torchrc fit: --robot needs a robot name")
            robot, i = value, i + used
            continue
        if key in _ROBOT_KEYS and robot is None:
            robot = value
        if key == "--config":
            config_at = (len(out), used)
        out += args[i:i + used]
        i += used
    if any(a == "--robot" for a in args) or any(a.startswith("--robot=") for a in args):
        out += ["--model.init_args.robot", str(robot)]
    if no_preset or robot is None or config_at is None:
        return out, None
    j, used = config_at
    name = out[j + 1] if used == 2 else out[j].split("=", 1)[1]
    path = preset_path(name, robot)
    if path is None:
        return out, None
    if used == 2:
        out[j + 1] = str(path)
    else:
        out[j] = f"--config={path}"
    return out, f"{name}: the {robot} preset {path.parent.name}/{path.name} (--no-preset: the " \
                "packaged config)"
