"""On-disk cache of generated ground truth (never committed).

Files live in ``cache_dir()``: ``$TORCHRC_CACHE`` if set, else ``~/.cache/torchrc``. Each entry is
``<name>-<key[:20]>.pt`` where the key is a SHA-256 over everything that determines the data
(the URDF's bytes, joint order and tip links, the target pattern and offsets, the controller's
settings, ``DATA_VERSION``). A changed URDF or setting gives a new key, so stale data is never
read; an entry that cannot be read or whose stored key differs is regenerated.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

__all__ = ["DATA_VERSION", "cache_dir", "cache_key", "cached", "robot_fingerprint"]

#: Bump when the generation code changes in a way that changes the data.
DATA_VERSION = 2


def cache_dir(path=None) -> Path:
    """The cache folder: ``path`` if given, else ``$TORCHRC_CACHE``, else ``~/.cache/torchrc``."""
    if path is not None:
        return Path(path)
    env = os.environ.get("TORCHRC_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "torchrc"


def _canon(x):
    """JSON-able canonical form; tensors/arrays become (dtype, shape, sha256 of bytes)."""
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    if isinstance(x, np.ndarray):
        a = np.ascontiguousarray(x)
        return {"dtype": str(a.dtype), "shape": list(a.shape),
                "sha256": hashlib.sha256(a.tobytes()).hexdigest()}
    if isinstance(x, dict):
        return {str(k): _canon(v) for k, v in sorted(x.items(), key=lambda kv: str(kv[0]))}
    if isinstance(x, (list, tuple)):
        return [_canon(v) for v in x]
    if isinstance(x, bytes):
        return {"bytes_sha256": hashlib.sha256(x).hexdigest()}
    if isinstance(x, Path):
        return str(x)
    if isinstance(x, float):
        return repr(x)
    return x


def cache_key(**parts) -> str:
    """SHA-256 hex digest of the canonical JSON of ``parts`` (plus ``DATA_VERSION``)."""
    blob = json.dumps(_canon({"version": DATA_VERSION, **parts}), sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def robot_fingerprint(robot, urdf: bytes | None = None) -> dict:
    """What identifies a robot's kinematics: its URDF bytes (``urdf``, else read from
    ``robot.path``), joint order, tip links, dtype, and a description's adaptations (locked
    joints, tool frames; absent for a plain URDF, so its keys are unchanged)."""
    fp = {"urdf": Path(robot.path).read_bytes() if urdf is None else urdf,
          "joints": list(robot.joint_names), "tips": list(robot.tip_links),
          "dtype": str(robot.dtype)}
    if getattr(robot, "adaptations", None):    # locked joints, tool frames of a description
        fp["adaptations"] = robot.adaptations
    return fp


def _check_writable(folder: Path, directory) -> None:
    """``OSError`` naming the folder and where it came from when the cache cannot be written."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".write-test-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        if directory is not None:
            source = "the cache_dir argument"
        elif os.environ.get("TORCHRC_CACHE"):
            source = "TORCHRC_CACHE"
        else:
            source = "the default ~/.cache/torchrc; set TORCHRC_CACHE to choose another"
        raise OSError(f"cache folder {folder} ({source}) is not writable: {exc.strerror or exc}; "
                      "point TORCHRC_CACHE to a writable folder") from exc


def cached(name: str, key: str, build: Callable[[], dict], *, directory=None,
           enabled: bool = True) -> tuple[dict, bool]:
    """Load entry ``name``/``key`` or build it (a dict of tensors and plain values) and store it.

    Returns ``(data, from_cache)``. With ``enabled=False`` the cache is neither read nor written.
    Writing is atomic (temporary file + rename) so concurrent runs never read half a file. An
    unwritable cache folder raises ``OSError`` naming it (and ``TORCHRC_CACHE``) before ``build``.
    """
    if not enabled:
        return build(), False
    folder = cache_dir(directory)
    path = folder / f"{name}-{key[:20]}.pt"
    if path.is_file():
        try:
            data = torch.load(path, map_location="cpu", weights_only=True)
            if isinstance(data, dict) and data.get("_key") == key:
                data.pop("_key")
                return data, True
        except Exception:  # noqa: BLE001, S110 - unreadable entry: regenerate it
            pass
    _check_writable(folder, directory)  # before the (long) generation, not after it
    data = build()
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{name}-", suffix=".tmp")
    os.close(fd)
    try:
        torch.save({**data, "_key": key}, tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return data, False
