"""The one private cache folder of torchrc, checked before anything in it is trusted.

``root()`` is ``$TORCHRC_CACHE`` if set, else ``~/.cache/torchrc``; ``private_dir(name)`` is a
sub-folder of it (``native`` for compiled code, ``data`` for generated ground truth, ...).

Anything loaded from a cache can run code (numba's cached machine code, pickled torch files), so a
cache folder is a trust boundary. The rule, as ssh's ``StrictModes``: the folder must be owned
by the user, mode 0700, not a link; and no folder above it may be writable by another user
unless it has the sticky bit (``/tmp``), since whoever can rename entries of a parent can swap the
folder between a check and a use. Then path-based opens below the folder are safe.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from torchrc.errors import CacheError

__all__ = ["private_dir", "root"]


def root() -> Path:
    """``$TORCHRC_CACHE`` if set, else ``~/.cache/torchrc`` (not created, not checked)."""
    env = os.environ.get("TORCHRC_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "torchrc"


def _check_ancestors(folder: Path) -> None:
    """Refuse ``folder`` if a parent can be rewritten by another user (no sticky bit)."""
    uid = os.getuid()
    for parent in folder.absolute().parents:
        try:
            st = os.stat(parent)
        except OSError as exc:
            raise CacheError(f"cache folder {folder}: cannot check its parent {parent}: {exc}") from exc
        foreign_owner = st.st_uid not in (uid, 0)
        others_write = st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)
        if (foreign_owner or others_write) and not st.st_mode & stat.S_ISVTX:
            who = f"owned by uid {st.st_uid}" if foreign_owner else \
                f"writable by group or others (mode {stat.S_IMODE(st.st_mode):o})"
            raise CacheError(
                f"cache folder {folder} lies under {parent}, which is {who} without the sticky "
                "bit, so another user could swap the cache; point TORCHRC_CACHE at a folder of "
                "your own.")


def check_private(folder: Path) -> Path:
    """``folder`` if it is a real folder owned by the user, not group/other-writable, under
    safe parents; ``CacheError`` naming the problem otherwise."""
    try:
        st = os.lstat(folder)
    except OSError as exc:
        raise CacheError(f"cache folder {folder} is not usable: {exc}") from exc
    if not stat.S_ISDIR(st.st_mode):
        raise CacheError(f"cache {folder} is not a folder (a link or file is refused)")
    if st.st_uid != os.getuid():
        raise CacheError(
            f"cache folder {folder} is owned by uid {st.st_uid}, not by you (uid {os.getuid()}); "
            "refusing to load from it. Point TORCHRC_CACHE at a folder of your own.")
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise CacheError(
            f"cache folder {folder} is writable by group or others "
            f"(mode {stat.S_IMODE(st.st_mode):o}); refusing to load from it. "
            f"Fix with: chmod 700 {folder}")
    _check_ancestors(folder)
    return folder


def private_dir(name: str, create: bool = True) -> Path:
    """The checked private sub-folder ``root()/name``.

    Parameters
    ----------
    name : str
        The sub-folder's name (one per cache: ``"numba"``, ``"native"``, ...).
    create : bool, default True
        Create it (and its parents) with mode 0700 when missing.

    Returns
    -------
    Path
        The folder, checked by ``check_private``.

    Raises
    ------
    CacheError
        It cannot be created, or it (or a parent) cannot be trusted.
    """
    folder = root() / name
    if create:
        try:
            folder.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
            folder.mkdir(mode=0o700, exist_ok=True)
        except OSError as exc:
            raise CacheError(f"cannot create the cache folder {folder}: {exc}") from exc
    return check_private(folder)
