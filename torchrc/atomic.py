"""Atomic, link-safe file writes: the one way torchrc writes a file it will be judged by.

``atomic_write(path, data)`` and ``with atomic_path(path) as tmp: writer(tmp)``:

1. the target's folder is opened once as a directory descriptor (missing folders created); inside
   an output root (``root=``, or the root of an active ``OutputFolder``
   that contains ``path``) every folder between the root and the file is opened with
   ``O_NOFOLLOW``, so a symbolic link anywhere below the root is refused
   (``OutputPathError``) and ``..`` cannot leave it;
2. a temporary file with an unpredictable name is created in that folder with ``O_CREAT|O_EXCL|
   O_NOFOLLOW`` (mode 0600): it cannot be an existing file or a planted link, and no fixed name
   such as ``FILE.tmp`` is ever opened;
3. the data is written (``atomic_path`` hands a third-party writer the temporary path, reached
   through the pinned folder descriptor: ``/proc/self/fd/N/name`` on Linux), re-opened with
   ``O_NOFOLLOW`` (it must still be a regular file), hashed (SHA-256), ``fsync``-ed, given its final
   mode (``0666 & ~umask``; ``private=True`` keeps 0600), and renamed onto the target in the same
   folder (atomic: readers see the old file or the new one, never half of one; a link at the
   target name is replaced, not followed); the folder is ``fsync``-ed;
4. on any error the temporary file is removed and the target is untouched.

Every successful write is reported, as ``(path, sha256, size)``, to the registered observers
whose root contains it (``observe``): this is how an output folder's manifest records each
file the moment torchrc creates it.

This module imports nothing from torchrc but ``torchrc.errors``, so every layer may use it.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import secrets
import stat
from collections.abc import Iterator
from pathlib import Path
from typing import Protocol

from torchrc.errors import OutputPathError

__all__ = ["Observer", "atomic_path", "atomic_write", "file_digest", "observe", "open_folder",
           "unobserve"]


class Observer(Protocol):
    """Something that wants to know about the files written below ``root``."""

    root: Path

    def on_write(self, path: Path, sha256: str, size: int) -> None:
        """Called after each atomic write below ``root``.

        Parameters
        ----------
        path : Path
            The file written (as the writer named it).
        sha256 : str
            Hex SHA-256 of its content.
        size : int
            Its size in bytes.
        """


_observers: list[Observer] = []


def observe(obs: Observer) -> None:
    """Report every later atomic write below ``obs.root`` to ``obs.on_write``.

    Parameters
    ----------
    obs : Observer
        The observer to register (its ``root`` and ``on_write``).
    """
    _observers.append(obs)


def unobserve(obs: Observer) -> None:
    """Stop reporting to ``obs`` (nothing happens if it is not registered).

    Parameters
    ----------
    obs : Observer
        An observer given to ``observe``.
    """
    with contextlib.suppress(ValueError):
        _observers.remove(obs)


def _lexical(path: Path) -> Path:
    return Path(os.path.abspath(path))


def _inside(path: Path, root: Path) -> bool:
    return path == root or root in path.parents


def _root_for(path: Path) -> tuple[Path | None, list[Observer]]:
    """The innermost output root containing ``path`` (lexically, after ``..`` is resolved) and
    the observers to tell (every one containing it). A path that *names* a root but whose ``..`` climbs out is refused."""
    norm = _lexical(path)
    raw = Path(os.path.join(os.getcwd(), path)) if not Path(path).is_absolute() else Path(path)
    roots = []
    for obs in _observers:
        r = _lexical(obs.root)
        if _inside(norm, r):
            roots.append(obs)
        elif raw.parts[:len(r.parts)] == r.parts:
            raise OutputPathError(f"{path} leaves the output folder {obs.root} (through '..')")
    if not roots:
        return None, []
    root = max((_lexical(o.root) for o in roots), key=lambda p: len(p.parts))
    return root, roots


def _open_dir(name: str | os.PathLike, dir_fd: int | None, shown: Path) -> int:
    flags = os.O_RDONLY | os.O_DIRECTORY | getattr(os, "O_CLOEXEC", 0) | os.O_NOFOLLOW
    try:
        return os.open(name, flags, dir_fd=dir_fd)
    except OSError as exc:
        if exc.errno in (errno.ELOOP, errno.ENOTDIR, errno.EMLINK):
            try:
                st = os.lstat(name, dir_fd=dir_fd)
            except OSError:
                st = None
            if st is not None and stat.S_ISLNK(st.st_mode):
                raise OutputPathError(f"{shown} is a symbolic link; torchrc does not write "
                                      "through links inside an output folder (replace it by a "
                                      "real folder)") from None
            raise OutputPathError(f"{shown} is not a folder") from None
        raise


def open_folder(folder: str | os.PathLike, root: str | os.PathLike | None = None) -> int:
    """A directory descriptor of ``folder`` (created with its missing parents).

    Parameters
    ----------
    folder : str or os.PathLike
        The folder to open.
    root : str or os.PathLike, optional
        A folder containing ``folder``: every component below it is opened without following
        links; ``root`` itself may be a link (the user chose it).

    Returns
    -------
    int
        An open directory descriptor; the caller closes it.

    Raises
    ------
    OutputPathError
        A component below ``root`` is a link or not a folder, or ``folder`` leaves ``root``.
    """
    folder = _lexical(Path(folder))
    if root is None:
        folder.mkdir(parents=True, exist_ok=True)
        return os.open(folder, os.O_RDONLY | os.O_DIRECTORY | getattr(os, "O_CLOEXEC", 0))
    root = _lexical(Path(root))
    if not _inside(folder, root):
        raise OutputPathError(f"{folder} is outside the output folder {root}")
    root.mkdir(parents=True, exist_ok=True)
    fd = os.open(root, os.O_RDONLY | os.O_DIRECTORY | getattr(os, "O_CLOEXEC", 0))
    shown = root
    try:
        for part in folder.relative_to(root).parts:
            shown = shown / part
            try:
                nfd = _open_dir(part, fd, shown)
            except FileNotFoundError:
                with contextlib.suppress(FileExistsError):
                    os.mkdir(part, 0o777, dir_fd=fd)
                nfd = _open_dir(part, fd, shown)
            os.close(fd)
            fd = nfd
    except BaseException:
        os.close(fd)
        raise
    return fd


def file_digest(fd: int) -> tuple[str, int]:
    """SHA-256 and size of an open file, read from its start.

    Parameters
    ----------
    fd : int
        A file descriptor open for reading (its offset is moved).

    Returns
    -------
    tuple of (str, int)
        The hex SHA-256 digest and the size in bytes.
    """
    h = hashlib.sha256()
    size = 0
    os.lseek(fd, 0, os.SEEK_SET)
    while True:
        block = os.read(fd, 1 << 20)
        if not block:
            break
        h.update(block)
        size += len(block)
    return h.hexdigest(), size


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _tmp_path(dfd: int, folder: Path, name: str) -> Path:
    pinned = Path(f"/proc/self/fd/{dfd}")
    return pinned / name if pinned.is_dir() else folder / name


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, root: str | os.PathLike | None = None,
                private: bool = False) -> Iterator[Path]:
    """Context manager: a fresh temporary path in ``path``'s folder, renamed onto ``path`` on
    success and removed on error (the steps are in the module docstring).

    Parameters
    ----------
    path : str or os.PathLike
        The file to write.
    root : str or os.PathLike, optional
        The output folder ``path`` must stay in (default: the root of an observer containing it,
        else none).
    private : bool, default False
        Keep mode 0600 (else ``0666 & ~umask``).

    Yields
    ------
    Path
        The temporary path to write to (a regular file that exists, empty).

    Raises
    ------
    OutputPathError
        A link below the root, a path that leaves it, or a temporary file replaced during the
        write.
    """
    path = Path(path)
    found, observers = _root_for(path)
    root = found if root is None else root
    dfd = open_folder(path.parent, root)
    name = path.name
    tmp = f".{name}.{secrets.token_hex(8)}.tmp"
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW
                     | getattr(os, "O_CLOEXEC", 0), 0o600, dir_fd=dfd)
        os.close(fd)
        try:
            yield _tmp_path(dfd, path.parent, tmp)
            try:
                fd = os.open(tmp, os.O_RDONLY | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0),
                             dir_fd=dfd)
            except OSError as exc:
                raise OutputPathError(f"the temporary file of {path} was replaced during the "
                                      f"write ({exc.strerror}); nothing written") from None
            try:
                if not stat.S_ISREG(os.fstat(fd).st_mode):
                    raise OutputPathError(f"the temporary file of {path} is not a regular file")
                digest, size = file_digest(fd)
                os.fchmod(fd, 0o600 if private else 0o666 & ~_umask())
                os.fsync(fd)
            finally:
                os.close(fd)
            os.replace(tmp, name, src_dir_fd=dfd, dst_dir_fd=dfd)
            with contextlib.suppress(OSError):
                os.fsync(dfd)
        finally:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp, dir_fd=dfd)
    finally:
        os.close(dfd)
    for obs in observers:
        obs.on_write(path, digest, size)


def atomic_write(path: str | os.PathLike, data: bytes | str, *,
                 root: str | os.PathLike | None = None, private: bool = False) -> Path:
    """Write ``data`` to ``path`` atomically (the steps are in the module docstring).

    Parameters
    ----------
    path : str or os.PathLike
        The file to write.
    data : bytes or str
        The content (a str is written as UTF-8).
    root : str or os.PathLike, optional
        The output folder ``path`` must stay in (see ``atomic_path``).
    private : bool, default False
        Keep mode 0600.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    OutputPathError
        As ``atomic_path``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = atomic_write(pathlib.Path(tempfile.mkdtemp()) / "a.txt", "hello")
    >>> p.read_text()
    'hello'
    """
    blob = data.encode() if isinstance(data, str) else bytes(data)
    with atomic_path(path, root=root, private=private) as tmp:
        fd = os.open(tmp, os.O_WRONLY | os.O_TRUNC | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0))
        try:
            view = memoryview(blob)
            while view:
                view = view[os.write(fd, view):]
        finally:
            os.close(fd)
    return Path(path)
