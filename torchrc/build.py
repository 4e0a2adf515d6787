"""Building, caching and loading torchrc's optional C kernels safely.

Two small C sources are compiled on first use: the reservoir's step (``reservoir/kernel.c``,
:mod:`torchrc.reservoir.native`) and the kinematic tree's forward kinematics
(``robot/kernel.c``, :mod:`torchrc.robot.native`). Each library is cached under
``$TORCHRC_CACHE/native`` (default ``~/.cache/torchrc/native``), named by a hash of the source,
the compiler, the flags and the CPU.
Loading a shared library runs code, so the cache is treated as a trust boundary:

* The folder is private to the user: created with mode 0700; an existing one that is group- or
  world-writable or owned by another user is refused (:class:`CacheError`, a clear message; the
  reservoir then uses PyTorch ops).
* Every library is verified before it is loaded: its SHA-256 is recorded at build time in a side
  file ``<name>.so.sha256`` (written atomically) and checked at load. A missing, planted,
  truncated or junk ``.so`` (or one without a matching record) is rebuilt, never loaded. The
  library is loaded from the file descriptor whose bytes were hashed (``/proc/self/fd`` on Linux),
  so a file swapped between the check and the load is not the one loaded.
* The compiler runs with a timeout (``TORCHRC_CC_TIMEOUT`` seconds, default 120); a compiler that
  hangs gives a clear error (and the PyTorch fallback), not a hung library.
* Builds go into a private temporary folder inside the cache and are moved in place with an atomic
  rename, so concurrent builders never see half a file.

Control: ``TORCHRC_CC`` picks the compiler (default ``cc``), ``TORCHRC_CC_TIMEOUT`` its timeout.
"""

from __future__ import annotations

import hashlib
import os
import platform
import shutil
import stat
import subprocess
import tempfile
from pathlib import Path

from torchrc.atomic import atomic_write
from torchrc.errors import CacheError

__all__ = ["CacheError", "cache_dir", "compile_library", "dlopen", "open_verified", "sha256_of"]

FLAGS = ["-O3", "-march=native", "-fPIC", "-shared", "-fopenmp-simd", "-fno-math-errno"]
#: link variants tried in order: with the vector math library (``-DRC_MVEC``), then without
MVEC_VARIANTS = ((["-DRC_MVEC"], ["-lmvec", "-lm"]), ([], ["-lm"]))


def cache_dir(create: bool = True) -> Path:
    """The private kernel cache folder ``private_dir("native")`` (:mod:`torchrc.cachedir`),
    checked (and created with mode 0700 if ``create``).

    Raises :class:`CacheError` if it is not a folder, is owned by another user, is group- or
    world-writable, or lies under a folder another user could rename entries in (no sticky bit).
    """
    from torchrc.cachedir import private_dir

    return private_dir("native", create=create)


def _open_folder(folder: Path) -> int:
    """A descriptor of ``folder`` opened once (no link followed) and checked by ``fstat``: every
    file of the cache is then opened relative to it, so swapping the folder after the check
    changes nothing."""
    try:
        dfd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY | getattr(os, "O_NOFOLLOW", 0))
    except OSError as exc:
        raise CacheError(f"kernel cache folder {folder} is not usable: {exc}") from exc
    st = os.fstat(dfd)
    if st.st_uid != os.getuid() or st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        os.close(dfd)
        raise CacheError(f"kernel cache folder {folder} changed owner or mode while in use")
    return dfd


def sha256_of(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _cpu_id() -> str:
    try:
        text = Path("/proc/cpuinfo").read_text()
        lines = [ln for ln in text.splitlines() if ln.startswith(("model name", "flags"))]
        return "\n".join(sorted(set(lines)))
    except OSError:
        return platform.processor()


def _timeout() -> float:
    raw = os.environ.get("TORCHRC_CC_TIMEOUT", "120")
    try:
        value = float(raw)
    except ValueError:
        raise CacheError(f"TORCHRC_CC_TIMEOUT must be a number of seconds, got {raw!r}") from None
    if not value > 0:
        raise CacheError(f"TORCHRC_CC_TIMEOUT must be > 0, got {raw!r}")
    return value


def open_verified(path: Path, dir_fd: int | None = None) -> int | None:
    """An open read-only descriptor of ``path`` if its bytes match the recorded SHA-256, else None
    (missing file or record, mismatch: the caller rebuilds). ``dir_fd``: the cache folder's
    descriptor (:func:`_open_folder`); both files are opened relative to it, without following
    links. The caller closes the descriptor."""
    own = dir_fd is None
    dfd = _open_folder(path.parent) if own else dir_fd
    flags = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0)
    try:
        try:
            rfd = os.open(path.name + ".sha256", flags, dir_fd=dfd)
            with os.fdopen(rfd, "rb") as f:
                expected = f.read().decode(errors="replace").strip()
            fd = os.open(path.name, flags, dir_fd=dfd)
        except OSError:
            return None
        try:
            if not stat.S_ISREG(os.fstat(fd).st_mode):
                raise OSError("not a regular file")
            with os.fdopen(os.dup(fd), "rb") as f:
                digest = sha256_of(f.read())
        except OSError:
            os.close(fd)
            return None
        if digest != expected:
            os.close(fd)
            return None
        return fd
    finally:
        if own:
            os.close(dfd)


def _compiler_id(cc: str) -> str:
    """The resolved compiler binary and the SHA-256 of its bytes: a wrapper found on PATH once
    gets cache entries of its own, never the real compiler's (and the other way round)."""
    found = shutil.which(cc)
    if found is None:
        raise RuntimeError(f"C compiler {cc!r} not found")
    real = os.path.realpath(found)
    try:
        with open(real, "rb") as f:
            return f"{real}\0{hashlib.sha256(f.read()).hexdigest()}"
    except OSError as exc:
        raise RuntimeError(f"C compiler {cc!r} ({real}) cannot be read: {exc}") from None


def _run_compiler(cmd: list, cwd: str, timeout: float, cc: str) -> subprocess.CompletedProcess:
    """``cmd`` in its own process group; on timeout the whole group is killed (a compiler's
    children included) and a RuntimeError says so."""
    import signal

    proc = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.communicate()
        raise RuntimeError(f"C compiler {cc!r} did not finish within {timeout:g} s "
                           "(set TORCHRC_CC_TIMEOUT to wait longer)") from None
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)


def compile_library(source_path: Path, prefix: str, defines=(), variants=MVEC_VARIANTS
                    ) -> tuple[Path, int]:
    """Build (or find verified in the cache) the library of the C file ``source_path`` with the
    ``-D`` ``defines``, trying the link ``variants`` ((extra flags, libraries), ...) in order.
    Returns its path (``<prefix>_<hash>.so``) and an open descriptor of the verified bytes (the
    caller closes it, or keeps it open for :func:`dlopen`).

    Raises :class:`CacheError` (untrusted cache folder) or RuntimeError (no compiler, the
    compiler failed or timed out).
    """
    cc = os.environ.get("TORCHRC_CC", "cc")
    compiler = _compiler_id(cc)
    source = Path(source_path).read_text()
    timeout = _timeout()
    folder = cache_dir()
    dfd = _open_folder(folder)
    try:
        return _build(source, prefix, defines, variants, cc, compiler, timeout, folder, dfd)
    finally:
        os.close(dfd)


def _build(source, prefix, defines, variants, cc, compiler, timeout, folder, dfd):
    errors = []
    for extra, libs in variants:
        flags = [*FLAGS, *defines, *extra]
        blob = "\0".join([source, cc, compiler, *flags, *libs, _cpu_id()])
        key = hashlib.sha256(blob.encode()).hexdigest()[:16]
        path = folder / f"{prefix}_{key}.so"
        fd = open_verified(path, dfd)
        if fd is not None:
            return path, fd
        with tempfile.TemporaryDirectory(dir=folder) as tmp:  # mode 0700
            (Path(tmp) / "rc.c").write_text(source)
            out = Path(tmp) / "rc.so"
            cmd = [cc, *flags, "rc.c", "-o", "rc.so", *libs]  # relative: reproducible bytes
            proc = _run_compiler(cmd, tmp, timeout, cc)
            if proc.returncode != 0:
                errors.append(proc.stderr.strip()[:1000])
                continue
            # keep a descriptor of the file we built: whatever happens to the cache entry later,
            # this is what gets loaded
            fd = os.open(out, os.O_RDONLY)
            with os.fdopen(os.dup(fd), "rb") as f:
                digest = sha256_of(f.read())
            # record first, then the library: a reader never finds a library without its record
            # (a record newer than the library only makes that reader rebuild)
            atomic_write(path.with_name(path.name + ".sha256"), digest, private=True)
            os.replace(out, path)  # atomic: concurrent builders never load half a file
            return path, fd
    raise RuntimeError(f"{cc} failed: {errors[-1]}")


def dlopen(path: Path, fd: int):
    """Load the library from the descriptor whose bytes were verified (Linux: ``/proc/self/fd``),
    else from ``path``. The descriptor must stay open for the life of the process: dlopen knows
    libraries by name, so a ``/proc/self/fd/N`` name must never be reused for another file."""
    import ctypes

    proc = f"/proc/self/fd/{fd}"
    if os.path.exists(proc):
        return ctypes.CDLL(proc)
    return ctypes.CDLL(str(path))
