"""On-disk cache of generated ground truth (never committed).

Files live in ``cache_dir()`` = ``torchrc.cachedir.private_dir("data")`` (``$TORCHRC_CACHE/data``,
default ``~/.cache/torchrc/data``), or in an explicit ``directory``; either folder must pass the
private-cache rules of ``torchrc.cachedir`` (a real folder owned by the user, not writable by
group or others, no parent another user could swap), else ``CacheError``.
Each entry is ``<name>-<key[:20]>.pt`` where the key is a SHA-256 over everything that determines
the data (the URDF's bytes, joint order and tip links, the target pattern and offsets, the
controller's settings, ``DATA_VERSION``). A changed URDF or setting gives a new key, so stale data
is never read.

An entry is one file: the line ``torchrc-cache 1 <sha256>`` and the ``torch.save`` bytes the
digest covers. It is used only if it is a regular file (not a link) owned by the user and not
writable by group or others, its digest matches, it loads with ``weights_only=True``, its stored key
matches, and the caller's ``verify`` accepts it (the ground-truth entries recompute the forward
kinematics of a sample of the cached joint angles and compare the tool tips with the targets and
stored residuals: ``torchrc.data.groundtruth.check_sample``). Anything else is regenerated,
with a ``TorchrcWarning`` saying why. Entries are written with
``torchrc.atomic.atomic_path`` (fresh temporary file, fsync, rename; mode 0600); a failed write
(a full disk) warns and returns the generated data uncached.
"""

from __future__ import annotations

import errno
import hashlib
import io
import json
import os
import stat
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from torchrc import cachedir
from torchrc.atomic import atomic_path
from torchrc.errors import TorchrcWarning

__all__ = ["DATA_VERSION", "cache_dir", "cache_key", "cached", "robot_fingerprint"]

#: Bump when the generation code changes in a way that changes the data.
DATA_VERSION = 2


#: First line of an entry: magic, format version, SHA-256 of the rest.
_MAGIC = b"torchrc-cache 1 "


def cache_dir(path: str | os.PathLike | None = None) -> Path:
    """The data cache folder (not created).

    Parameters
    ----------
    path : str or os.PathLike, optional
        An explicit folder.

    Returns
    -------
    Path
        ``path`` if given, else ``cachedir.root() / "data"``.
    """
    if path is not None:
        return Path(path)
    return cachedir.root() / "data"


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


def cache_key(**parts: Any) -> str:
    """The key of a cache entry.

    Parameters
    ----------
    **parts
        Everything that determines the data: tensors and arrays (hashed by dtype, shape and
        bytes), dicts, lists, bytes, paths and plain values.

    Returns
    -------
    str
        The SHA-256 hex digest of the canonical JSON of ``parts`` (plus ``DATA_VERSION``).
    """
    blob = json.dumps(_canon({"version": DATA_VERSION, **parts}), sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def robot_fingerprint(robot: Any, urdf: bytes | None = None) -> dict:
    """What identifies a robot's kinematics, for ``cache_key``.

    Parameters
    ----------
    robot : ToolKinematics
        The robot (its ``path``, ``joint_names``, ``tip_links``, ``dtype`` and, for a
        description, ``adaptations``).
    urdf : bytes, optional
        The URDF's bytes (default: read from ``robot.path``).

    Returns
    -------
    dict
        The URDF bytes, joint order, tip links, dtype, and a description's adaptations (locked
        joints, tool frames; absent for a plain URDF, so its keys are unchanged).
    """
    fp = {"urdf": Path(robot.path).read_bytes() if urdf is None else urdf,
          "joints": list(robot.joint_names), "tips": list(robot.tip_links),
          "dtype": str(robot.dtype)}
    if getattr(robot, "adaptations", None):    # locked joints, tool frames of a description
        fp["adaptations"] = robot.adaptations
    return fp


def _source(directory) -> str:
    if directory is not None:
        return "the cache_dir argument"
    if os.environ.get("TORCHRC_CACHE"):
        return "TORCHRC_CACHE"
    return "the default ~/.cache/torchrc; set TORCHRC_CACHE to choose another"


def _folder(directory) -> Path:
    """The checked cache folder (created 0700). ``OSError`` naming the folder and where it came
    from when it cannot be created; ``CacheError`` when it cannot be trusted."""
    folder = cache_dir(directory)
    try:
        folder.parent.mkdir(parents=True, exist_ok=True)
        folder.mkdir(mode=0o700, exist_ok=True)
        if not os.access(folder, os.W_OK | os.X_OK):
            raise PermissionError(errno.EACCES, "permission denied")
    except OSError as exc:
        raise OSError(f"cache folder {folder} ({_source(directory)}) is not writable: "
                      f"{exc.strerror or exc}; point TORCHRC_CACHE to a writable folder") from None
    return cachedir.check_private(folder)


def _read_entry(path: Path) -> bytes | str:
    """The payload of an entry, or a string saying why it cannot be trusted."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    except FileNotFoundError:
        return ""
    except OSError as exc:
        return f"it cannot be opened ({exc.strerror}; a link is refused)"
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            return "it is not a regular file"
        if st.st_uid != os.getuid():
            return f"it is owned by uid {st.st_uid}, not by you"
        if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
            return f"it is writable by group or others (mode {stat.S_IMODE(st.st_mode):o})"
        with os.fdopen(os.dup(fd), "rb") as f:
            blob = f.read()
    finally:
        os.close(fd)
    head, _, payload = blob.partition(b"\n")
    if not head.startswith(_MAGIC):
        return "it is not a torchrc cache entry (no digest line)"
    if hashlib.sha256(payload).hexdigest().encode() != head[len(_MAGIC):]:
        return "its contents do not match its digest (corrupted or modified)"
    return payload


def _load(path: Path, key: str, verify) -> tuple[dict | None, str]:
    payload = _read_entry(path)
    if isinstance(payload, str):
        return None, payload
    try:
        data = torch.load(io.BytesIO(payload), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unpickling problem: regenerate
        return None, f"it cannot be loaded ({type(exc).__name__})"
    if not isinstance(data, dict) or data.get("_key") != key:
        return None, "its stored key differs"
    data.pop("_key")
    if verify is not None:
        why = verify(data)
        if why:
            return None, why
    return data, ""


def _store(path: Path, data: dict, key: str) -> None:
    buf = io.BytesIO()
    torch.save({**data, "_key": key}, buf)
    payload = buf.getvalue()
    try:
        with atomic_path(path, private=True) as tmp:
            with open(tmp, "wb") as f:
                f.write(_MAGIC + hashlib.sha256(payload).hexdigest().encode() + b"\n")
                f.write(payload)
    except OSError as exc:
        warnings.warn(f"could not store the data cache entry {path.name} in {path.parent} "
                      f"({exc.strerror or exc}); continuing without caching it", TorchrcWarning,
                      stacklevel=3)


def cached(name: str, key: str, build: Callable[[], dict], *,
           directory: str | os.PathLike | None = None, enabled: bool = True,
           verify: Callable[[dict], str] | None = None) -> tuple[dict, bool]:
    """Load entry ``name``/``key``, or build it and store it.

    Parameters
    ----------
    name : str
        The entry's name (the file is ``<name>-<key[:20]>.pt``).
    key : str
        Its ``cache_key``.
    build : callable
        ``build() -> dict`` of tensors and plain values, called on a miss.
    directory : str or os.PathLike, optional
        The cache folder (default ``cache_dir``).
    enabled : bool, default True
        With ``False`` the cache is neither read nor written.
    verify : callable, optional
        ``verify(data) -> str``: an empty string accepts a loaded entry, else the reason it is
        wrong (the entry is then regenerated, with a warning).

    Returns
    -------
    tuple of (dict, bool)
        ``(data, from_cache)``.

    Raises
    ------
    OSError
        The folder is not writable (the message names it and ``TORCHRC_CACHE``); it is checked
        before ``build``.
    CacheError
        The folder cannot be trusted (module docstring).
    """
    if not enabled:
        return build(), False
    folder = _folder(directory)
    path = folder / f"{name}-{key[:20]}.pt"
    data, why = _load(path, key, verify)
    if data is not None:
        return data, True
    if why:
        warnings.warn(f"data cache entry {path} is not used: {why}; regenerating it",
                      TorchrcWarning, stacklevel=2)
    data = build()
    _store(path, data, key)
    return data, False


