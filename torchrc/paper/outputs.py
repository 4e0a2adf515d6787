"""Output folders that never lose the user's files: a locked folder, a manifest of what torchrc
wrote (with content digests), link-safe atomic writes.

``torchrc reproduce --out DIR`` and ``torchrc sweep --out DIR`` write through ``OutputFolder``:

* **Lock.** A run holds an exclusive ``flock`` on ``DIR/.torchrc-lock`` for its whole length; a
  second run into the same folder is refused (``OutputBusyError``), so two
  runs never mix their outputs. The kernel drops the lock when the process dies (even SIGKILL).
* **Manifest.** ``DIR/.torchrc-manifest.json`` lists every file torchrc wrote, each with the SHA-256
  and size of the content it wrote. A file enters the manifest *when it is written* (every
  ``atomic_path`` write below ``DIR`` is reported to the open folder, and the
  manifest is rewritten at once), so a run killed with SIGKILL leaves a manifest that still names
  everything it wrote (status ``running``). Files torchrc did not write -- the user's, files saved
  into the folder during a run, files torchrc wrote that the user edited afterwards -- are never in
  it. TensorBoard event files (streamed by their writer, not written atomically) are recorded, with
  their digest, when the run ends; an event file of a killed run is kept (its name is unique, so
  it never blocks a rerun).
* **Rerun.** ``DIR`` must be missing, empty, or a previous torchrc output. The previous run's files
  are removed only where the file *still has the recorded digest*; a stale or crafted manifest that
  names a user file, or a recorded output the user has since edited, deletes nothing. A file that
  this run would replace but that is not such a verified output is refused (``FileExistsError``)
  unless ``overwrite=True`` (``--overwrite``), which replaces it and keeps every other file.
* **Paths.** Every output path must stay inside ``DIR``: a symbolic link below ``DIR`` (e.g.
  ``DIR/figures`` -> a user's folder) is refused (``OutputPathError``) before
  the run starts (for the planned outputs) and at every write; so is a path whose ``..`` leaves it.

A manifest that is unreadable, too large, too deeply nested or of the wrong shape is a
``ValueError`` naming it (one clear line); with ``overwrite`` it counts as empty.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import fnmatch
import json
import os
import re
import stat
from collections.abc import Iterable
from pathlib import Path, PurePosixPath

from torchrc import atomic
from torchrc.atomic import atomic_path, atomic_write
from torchrc.errors import OutputBusyError, OutputPathError

__all__ = ["LOCK", "MANIFEST", "OutputFolder", "atomic_path", "atomic_write",
           "atomic_write_text"]

#: The manifest file that marks a folder as torchrc output.
MANIFEST = ".torchrc-manifest.json"
#: The lock file a running torchrc holds an exclusive ``flock`` on.
LOCK = ".torchrc-lock"
#: Largest manifest read (bytes).
MAX_MANIFEST = 16 << 20
#: Streamed outputs recorded when the run ends: (folder below DIR, file-name pattern).
STREAMS = (("tb", "events.out.tfevents.*"),)
_HEX = re.compile(r"[0-9a-f]{64}")


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (``torchrc.atomic.atomic_write``).

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    text : str
        Its content (UTF-8).

    Returns
    -------
    Path
        ``path``.
    """
    return atomic_write(path, text)


def _check_rel(rel) -> str:
    """A manifest name: a relative POSIX path without ``..``, ``.`` or empty parts."""
    if not isinstance(rel, str) or not rel or "\x00" in rel:
        raise TypeError(f"file name {rel!r} is not a non-empty string")
    p = PurePosixPath(rel)
    if p.is_absolute() or any(part in ("", ".", "..") for part in rel.split("/")):
        raise ValueError(f"file name {rel!r} is not a plain relative path")
    if p.as_posix() in (MANIFEST, LOCK):
        raise ValueError(f"file name {rel!r} is reserved")
    return p.as_posix()


def _open_parent(root: Path, rel: str) -> int | None:
    """Descriptor of ``rel``'s folder, reached from ``root`` without following links; None if a
    folder on the way is missing, a link or not a folder."""
    parts = rel.split("/")[:-1]
    fd = os.open(root, os.O_RDONLY | os.O_DIRECTORY)
    for part in parts:
        try:
            nfd = os.open(part, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW, dir_fd=fd)
        except OSError:
            os.close(fd)
            return None
        os.close(fd)
        fd = nfd
    return fd


def _digest_of(root: Path, rel: str) -> tuple[str, int] | None:
    """(sha256, size) of the regular file ``root/rel`` (no link followed), else None."""
    dfd = _open_parent(root, rel)
    if dfd is None:
        return None
    try:
        fd = os.open(rel.split("/")[-1], os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK, dir_fd=dfd)
    except OSError:
        os.close(dfd)
        return None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return None
        return atomic.file_digest(fd)
    finally:
        os.close(fd)
        os.close(dfd)


def _remove_if(root: Path, rel: str, record: dict) -> bool:
    """Remove ``root/rel`` if it is a regular file with the recorded digest and size."""
    dfd = _open_parent(root, rel)
    if dfd is None:
        return False
    name = rel.split("/")[-1]
    try:
        try:
            fd = os.open(name, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK, dir_fd=dfd)
        except OSError:
            return False
        try:
            st = os.fstat(fd)
            if not stat.S_ISREG(st.st_mode) or st.st_size != record["size"]:
                return False
            if atomic.file_digest(fd)[0] != record["sha256"]:
                return False
        finally:
            os.close(fd)
        with contextlib.suppress(FileNotFoundError):
            os.unlink(name, dir_fd=dfd)
        return True
    finally:
        os.close(dfd)


def _walk(root: Path) -> tuple[set[str], set[str]]:
    """(files, links) below ``root`` as relative POSIX names; links are not followed."""
    files, links = set(), set()
    for top, dirs, names in os.walk(root, followlinks=False):
        rel_top = Path(top).relative_to(root)
        for d in list(dirs):
            if os.path.islink(os.path.join(top, d)):
                links.add((rel_top / d).as_posix())
                dirs.remove(d)
        for n in names:
            rel = (rel_top / n).as_posix()
            if os.path.islink(os.path.join(top, n)):
                links.add(rel)
            elif rel not in (MANIFEST, LOCK):
                files.add(rel)
    return files, links


class OutputFolder:
    """An output folder for one run of ``tool`` (see module docstring).

    ``planned``: output names (relative paths) this run will write; an existing file of such a
    name that is not a verified torchrc output is refused without ``overwrite``. Use as a context
    manager: on entry the folder is locked and checked and the previous run's verified outputs are
    removed; during the run every atomic write below it is recorded; on exit the manifest gets
    the run's status (``complete`` or ``failed``) and the lock is released.
    """

    def __init__(self, root: str | os.PathLike, tool: str, *, overwrite: bool = False,
                 planned: Iterable[str] = ()) -> None:
        self.root = Path(root)
        self.tool = tool
        self.overwrite = overwrite
        self.planned = [_check_rel(Path(p).as_posix()) for p in planned]
        self.files: dict[str, dict] = {}
        self.removed: list[str] = []
        self._lock_fd: int | None = None
        self._before: set[str] = set()
        self._status = "running"
        self._previous: dict[str, dict] = {}

    # ------------------------------------------------------------------ manifest
    def previous(self) -> dict[str, dict] | None:
        """name -> {"sha256", "size"} of the previous run's manifest; None without a manifest."""
        m = self.root / MANIFEST
        try:
            st = os.lstat(m)
        except FileNotFoundError:
            return None
        try:
            if not stat.S_ISREG(st.st_mode):
                raise ValueError("it is not a regular file")
            if st.st_size > MAX_MANIFEST:
                raise ValueError(f"it is larger than {MAX_MANIFEST >> 20} MiB")
            data = json.loads(m.read_bytes())
            files = data["files"]
            if isinstance(files, list):
                raise ValueError("it was written by an older torchrc and records no content "
                                 "digests, so no file in it can be verified")
            if not isinstance(files, dict):
                raise TypeError("'files' is not a mapping")
            out = {}
            for rel, rec in files.items():
                if not (isinstance(rec, dict) and isinstance(rec.get("sha256"), str)
                        and _HEX.fullmatch(rec["sha256"]) and isinstance(rec.get("size"), int)
                        and not isinstance(rec.get("size"), bool) and rec["size"] >= 0):
                    raise TypeError(f"the record of {rel!r} is not {{sha256, size}}")
                out[_check_rel(rel)] = {"sha256": rec["sha256"], "size": rec["size"]}
        except (OSError, ValueError, KeyError, TypeError, RecursionError, MemoryError) as exc:
            why = "it is nested too deeply" if isinstance(exc, RecursionError) else exc
            raise ValueError(f"{m} is not a usable torchrc manifest ({why}); move the folder "
                             "away or pass --overwrite") from None
        return out

    def write_manifest(self, status: str | None = None) -> None:
        """Write the manifest (the recorded files, the tool, torchrc's version, the status).

        Parameters
        ----------
        status : str, optional
            The run's new status (``"running"``, ``"complete"``, ``"failed"``); default: keep it.
        """
        from torchrc import __version__

        if status is not None:
            self._status = status
        data = {"tool": self.tool, "torchrc": __version__, "status": self._status,
                "files": {k: self.files[k] for k in sorted(self.files)}}
        atomic_write(self.root / MANIFEST, json.dumps(data, indent=1) + "\n", root=self.root)

    def on_write(self, path: Path, sha256: str, size: int) -> None:
        """An atomic write below the root finished: record it and rewrite the manifest.

        Parameters
        ----------
        path : Path
            The file written.
        sha256 : str
            Its hex SHA-256.
        size : int
            Its size in bytes.
        """
        rel = Path(os.path.abspath(path)).relative_to(Path(os.path.abspath(self.root))).as_posix()
        if rel.rsplit("/", 1)[-1] in (MANIFEST, LOCK):  # ours, or a nested output folder's
            return
        self.files[rel] = {"sha256": sha256, "size": size}
        self.write_manifest()

    # ------------------------------------------------------------------ checks
    def check(self) -> list[str]:
        """Validate the folder (module docstring); returns the previous outputs to remove (the
        ones that still have their recorded digest)."""
        root = self.root
        if root.exists() and not root.is_dir():
            raise OSError(f"output folder {root} is not writable: it is a file")
        if not root.is_dir():
            return []
        try:
            previous = self.previous()
        except ValueError:
            if not self.overwrite:
                raise
            previous = {}  # an unusable manifest: nothing counts as ours
        self._previous = previous or {}
        existing, links = _walk(root)
        bad = sorted(p for p in self.planned for link in links
                     if p == link or p.startswith(link + "/"))
        if bad:
            raise OutputPathError(
                f"output folder {root}: {bad[0]} would be written through the symbolic link "
                f"{next(k for k in links if bad[0] == k or bad[0].startswith(k + '/'))}; torchrc "
                "does not write through links (replace it by a real folder)")
        if existing and previous is None and not self.overwrite:
            raise FileExistsError(
                f"output folder {root} is not empty and is not a torchrc output (no {MANIFEST}); "
                "choose a new folder or pass --overwrite (files torchrc does not write are kept)")
        ours = sorted(rel for rel, rec in (previous or {}).items()
                      if rel in existing and _digest_of(root, rel) == (rec["sha256"], rec["size"]))
        clash = sorted(p for p in self.planned if p in existing and p not in ours)
        if clash and not self.overwrite:
            raise FileExistsError(
                f"output folder {root} holds {', '.join(clash[:5])}, which torchrc did not write "
                "(or which changed since it did) and would replace; move them away or pass "
                "--overwrite")
        return ours

    # ------------------------------------------------------------------ run
    def _lock(self) -> None:
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.root / LOCK, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW
                         | getattr(os, "O_CLOEXEC", 0), 0o644)
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                raise OutputPathError(f"{self.root / LOCK} is a symbolic link") from None
            raise OSError(f"output folder {self.root} is not writable: "
                          f"{exc.strerror or exc}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise OutputBusyError(f"output folder {self.root} is in use by another torchrc run "
                                  "(it holds the folder's lock); wait for it or choose another "
                                  "--out") from None
        self._lock_fd = fd

    def _unlock(self) -> None:
        if self._lock_fd is not None:
            os.close(self._lock_fd)  # releases the flock
            self._lock_fd = None

    def __enter__(self) -> OutputFolder:
        if self.root.exists() and not self.root.is_dir():
            raise OSError(f"output folder {self.root} is not writable: it is a file")
        self.check()  # refuse a foreign folder before leaving a lock file in it
        self._lock()
        try:
            stale = self.check()  # again, under the lock
            for rel in stale:
                if _remove_if(self.root, rel, self._previous[rel]):
                    self.removed.append(rel)
            self._prune_empty_dirs({rel.rsplit("/", 1)[0] for rel in self.removed if "/" in rel})
            self._before = _walk(self.root)[0]
            self.files = {}
            self.write_manifest("running")
        except BaseException:
            self._unlock()
            raise
        atomic.observe(self)
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        atomic.unobserve(self)
        try:
            self._record_streams()
            self.write_manifest("complete" if exc_type is None else "failed")
        finally:
            self._unlock()

    def _record_streams(self) -> None:
        """Record the streamed outputs (``STREAMS``) this run created, with their digests."""
        now = _walk(self.root)[0]
        for rel in sorted(now - self._before - set(self.files)):
            for folder, pattern in STREAMS:
                if rel.startswith(folder + "/") and fnmatch.fnmatch(rel.rsplit("/", 1)[-1],
                                                                    pattern):
                    d = _digest_of(self.root, rel)
                    if d is not None:
                        self.files[rel] = {"sha256": d[0], "size": d[1]}

    def written(self) -> list[str]:
        """Files this run wrote so far (relative paths)."""
        return sorted(self.files)

    def _prune_empty_dirs(self, dirs) -> None:
        """Remove the folders that held removed outputs once they are empty (up to the root)."""
        for d in sorted(dirs, key=lambda p: -len(p.split("/"))):
            parts = d.split("/")
            while parts:
                p = self.root.joinpath(*parts)
                if p.is_symlink():
                    break
                try:
                    p.rmdir()  # only an empty folder goes
                except OSError:
                    break
                parts.pop()
