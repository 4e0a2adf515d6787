"""Output folders that never lose the user's files: a manifest of what torchrc wrote, atomic writes.

``torchrc reproduce --out DIR`` and ``torchrc sweep --out DIR`` write through :class:`OutputFolder`:

* ``DIR`` must be missing, empty, or a previous torchrc output (it holds :data:`MANIFEST`, the list
  of files torchrc wrote there). Anything else is refused with ``FileExistsError`` unless
  ``overwrite=True`` (``--overwrite``).
* Only files listed in the manifest are ever deleted (the stale outputs of the previous run);
  a file torchrc did not write is never deleted. A file that one of this run's outputs would
  replace but that the manifest does not list (the user's) is refused without ``overwrite``.
* Files are written atomically (:func:`atomic_path`: a temporary file in the same folder, then
  ``os.replace``), so an interrupted run never leaves half a file under an output name.
* When the run ends (success or error), the manifest lists every file this run created or
  replaced; the user's files are not in it.

TensorBoard event files are streamed by their writer, not written atomically; they are listed in
the manifest like every other output.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path

__all__ = ["MANIFEST", "OutputFolder", "atomic_path", "atomic_write_text"]

#: The manifest file that marks a folder as torchrc output.
MANIFEST = ".torchrc-manifest.json"


@contextlib.contextmanager
def atomic_path(path):
    """Context manager yielding a temporary path next to ``path``; on success it is renamed onto
    ``path`` (atomic on one file system), on error removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def atomic_write_text(path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def _files(root: Path) -> dict[str, tuple]:
    """Relative path -> (inode, size, mtime_ns) of every file below ``root`` (manifest excluded)."""
    out = {}
    for p in root.rglob("*"):
        if p.is_file() and p.name != MANIFEST:
            st = p.stat()
            out[p.relative_to(root).as_posix()] = (st.st_ino, st.st_size, st.st_mtime_ns)
    return out


class OutputFolder:
    """An output folder for one run of ``tool`` (see module docstring).

    ``planned``: output names (relative paths) this run will write; an existing file of such a name
    that torchrc did not write is refused without ``overwrite``. Use as a context manager: on entry the folder is
    checked and the previous run's outputs are removed, on exit the manifest is written.
    """

    def __init__(self, root, tool: str, *, overwrite: bool = False, planned=()):
        self.root = Path(root)
        self.tool = tool
        self.overwrite = overwrite
        self.planned = [Path(p).as_posix() for p in planned]
        self._before: dict[str, tuple] = {}

    # ------------------------------------------------------------------ checks
    def previous(self) -> list[str] | None:
        """Files listed by the manifest of a previous run, or None when there is no manifest."""
        m = self.root / MANIFEST
        if not m.is_file():
            return None
        try:
            data = json.loads(m.read_text())
            files = data["files"]
            if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
                raise TypeError("files is not a list of names")
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"{m} is not a readable torchrc manifest ({exc}); move the folder "
                             "away or pass --overwrite") from exc
        return files

    def check(self) -> list[str]:
        """Validate the folder (module docstring); returns the previous outputs to remove."""
        root = self.root
        if root.exists() and not root.is_dir():
            raise OSError(f"output folder {root} is not writable: it is a file")
        try:
            previous = self.previous() if root.is_dir() else None
        except ValueError:
            if not self.overwrite:
                raise
            previous = []  # an unreadable manifest: nothing counts as ours
        existing = set(_files(root)) if root.is_dir() else set()
        ours = {f for f in (previous or []) if self._inside(f)}
        if existing and previous is None and not self.overwrite:
            raise FileExistsError(
                f"output folder {root} is not empty and is not a torchrc output (no {MANIFEST}); "
                "choose a new folder or pass --overwrite (files torchrc does not write are kept)")
        clash = sorted(p for p in self.planned if p in existing and p not in ours)
        if clash and not self.overwrite:
            raise FileExistsError(
                f"output folder {root} holds {', '.join(clash[:5])}, which torchrc did not write "
                "and would replace; move them away or pass --overwrite")
        return sorted(ours & existing)

    def _inside(self, rel: str) -> bool:
        p = (self.root / rel).resolve()
        try:
            p.relative_to(self.root.resolve())
        except ValueError:
            return False
        return rel != MANIFEST

    # ------------------------------------------------------------------ run
    def __enter__(self) -> OutputFolder:
        stale = self.check()
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            probe = self.root / f".write-test-{os.getpid()}"
            probe.write_text("ok")
            probe.unlink()
        except OSError as exc:
            raise OSError(f"output folder {self.root} is not writable: {exc.strerror or exc}") from exc
        for rel in stale:
            (self.root / rel).unlink(missing_ok=True)
        self._prune_empty_dirs({(self.root / rel).parent for rel in stale})
        self._before = _files(self.root)
        self.write_manifest(status="running")
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.write_manifest(status="complete" if exc_type is None else "failed")

    def written(self) -> list[str]:
        """Files this run created or replaced (relative paths)."""
        now = _files(self.root)
        return sorted(k for k, v in now.items() if self._before.get(k) != v)

    def write_manifest(self, status: str) -> None:
        from torchrc import __version__

        data = {"tool": self.tool, "torchrc": __version__, "status": status,
                "files": self.written()}
        atomic_write_text(self.root / MANIFEST, json.dumps(data, indent=1) + "\n")

    def _prune_empty_dirs(self, dirs) -> None:
        """Remove the folders that held removed outputs once they are empty (up to the root)."""
        root = self.root.resolve()
        todo = {d.resolve() for d in dirs}
        for d in sorted(todo, key=lambda p: -len(p.parts)):
            while d != root and root in d.parents:
                try:
                    d.rmdir()  # only an empty folder goes
                except OSError:
                    break
                d = d.parent
