"""numba's ``njit``, imported lazily and caching into torchrc's private cache folder.

``@njit`` marks a pure numpy function for compilation; nothing is imported or compiled until its
first call, so ``import torchrc`` does not load numba. Compiled code is cached
(``cache=True``) in ``private_dir("numba")`` (see ``torchrc.cachedir``: owned by the user,
0700, no parent another user could swap), never next to the source. If the folder cannot be
trusted, functions still compile, without an on-disk cache, and a warning says why. A damaged
cache entry (unreadable index or data file) is dropped and recompiled, with a warning.

numba checks a cached function against its own source file only, so a kernel whose callee (in
another file) changed would load stale machine code. The cache therefore lives in a sub-folder
named by ``kernel_digest`` (numba's version and the text of every torchrc file that holds
kernels): any change there starts a fresh sub-folder. Sub-folders unused for
``STALE_DAYS`` days are removed.

``TORCHRC_NUMBA_CACHE=0`` turns the on-disk cache off.
"""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

from torchrc.errors import CacheError, TorchrcWarning

__all__ = ["LazyJit", "address_intrinsic", "kernel_digest", "njit", "numba"]

#: cache sub-folders of other kernel versions unused for this many days are removed
STALE_DAYS = 14


@functools.cache
def numba() -> ModuleType:
    """The numba module (the first call imports it and teaches it the lazy wrappers' type).

    Returns
    -------
    ModuleType
        ``numba``.
    """
    import numba as nb
    from numba.core import types
    from numba.core.typing.typeof import typeof_impl

    # a LazyJit referenced from another compiled function is typed as its dispatcher, so the
    # kernels can call each other (compiling the callee on demand)
    typeof_impl.register(LazyJit)(lambda val, c: types.Dispatcher(val.compiled()))
    return nb


@functools.cache
def address_intrinsic() -> Any:
    """A numba intrinsic ``address(addr, like)``: the int64 address ``addr`` (``Tensor.data_ptr()``,
    ``ndarray.ctypes.data``) as a typed pointer to ``like``'s scalar type, for ``numba.carray``.

    Compiled code can then view a tensor's memory from its address alone, without building a
    numpy array per call: ``carray(address(p, np.float64(0)), (n,))`` inside an ``@njit``
    function. The caller keeps the memory alive (and contiguous, of that dtype) for the call.

    Returns
    -------
    numba intrinsic
        Callable only from compiled code.
    """
    nb = numba()
    types = nb.core.types

    @nb.extending.intrinsic
    def address(typingctx, addr, like):
        ptr_t = types.CPointer(like)

        def codegen(context, builder, sig, args):
            return builder.inttoptr(args[0], context.get_value_type(ptr_t))

        return ptr_t(addr, like), codegen

    return address


def kernel_digest(package: Path | None = None) -> str:
    """A digest of the compiled code's sources: numba's version and every ``.py`` file below
    ``package`` that mentions ``numba`` or ``njit`` (path and text).

    Parameters
    ----------
    package : Path, optional
        The package folder; torchrc's own by default.

    Returns
    -------
    str
        16 hex digits; it changes when any kernel file changes, not for other files.
    """
    package = Path(__file__).parent if package is None else Path(package)
    h = hashlib.sha256(numba().__version__.encode())
    for path in sorted(package.rglob("*.py")):
        text = path.read_bytes()
        if b"numba" in text or b"njit" in text:
            h.update(path.relative_to(package).as_posix().encode() + b"\0" + text + b"\0")
    return h.hexdigest()[:16]


def _prune(folder: Path, keep: Path) -> None:
    """Remove the sibling sub-folders of ``keep`` not used for ``STALE_DAYS`` days."""
    now = time.time()
    os.utime(keep)  # this one is in use
    for other in folder.iterdir():
        try:
            if other != keep and other.is_dir() and not other.is_symlink() \
                    and now - other.stat().st_mtime > STALE_DAYS * 86400:
                shutil.rmtree(other)
        except OSError:
            pass  # another process may be using or removing it


@functools.cache
def _cache_enabled() -> bool:
    if os.environ.get("TORCHRC_NUMBA_CACHE", "1") == "0":
        return False
    from torchrc.cachedir import private_dir

    try:
        top = private_dir("numba")  # checked first: a link here is refused
        folder = private_dir(f"numba/{kernel_digest()}")
        _prune(top, folder)
    except CacheError as exc:
        warnings.warn(f"numba cache disabled: {exc}", TorchrcWarning, stacklevel=3)
        return False
    numba().config.CACHE_DIR = str(folder)
    return True


def _guard_cache(dispatcher, name: str) -> None:
    """Make a damaged on-disk entry a cache miss: numba raises on an unreadable index or data
    file (e.g. ``UnpicklingError``); then the function's index is reset (``flush``) and the
    function recompiled, and a failed save only warns. (Wraps the dispatcher's cache object,
    numba's ``Dispatcher._cache``, which has no public accessor.)"""
    cache = getattr(dispatcher, "_cache", None)
    if cache is None or not hasattr(cache, "load_overload"):
        return
    load, save = cache.load_overload, cache.save_overload

    def load_overload(sig, target_context):
        try:
            return load(sig, target_context)
        except Exception as exc:  # noqa: BLE001 - any damage: recompile
            warnings.warn(f"numba cache entry of {name} is damaged ({type(exc).__name__}: "
                          f"{exc}); recompiling it", TorchrcWarning, stacklevel=2)
            try:
                cache.flush()
            except Exception:  # noqa: BLE001 - a read-only entry stays; the next save fails too
                pass
            return None

    def save_overload(sig, data):
        try:
            save(sig, data)
        except Exception as exc:  # noqa: BLE001 - the compiled code still runs
            warnings.warn(f"numba cache entry of {name} could not be saved ({exc})",
                          TorchrcWarning, stacklevel=2)

    cache.load_overload, cache.save_overload = load_overload, save_overload


class LazyJit:
    """A function compiled by numba on first call (see ``njit``).

    Callable from Python and from other compiled functions.

    Parameters
    ----------
    fn : callable
        The pure numpy function to compile (available as ``py_func``).
    options : dict
        Keyword arguments of ``numba.njit`` (``cache`` is set by torchrc).
    """

    def __init__(self, fn: Callable, options: dict) -> None:
        functools.update_wrapper(self, fn)
        self.py_func, self._options, self._dispatcher = fn, options, None

    def compiled(self) -> Any:
        """The numba dispatcher, compiled on the first call.

        Returns
        -------
        numba.core.registry.CPUDispatcher
            The dispatcher of ``py_func`` (cached on disk unless the cache is off).
        """
        if self._dispatcher is None:
            cache = _cache_enabled()
            dispatcher = numba().njit(cache=cache, **self._options)(self.py_func)
            if cache:
                _guard_cache(dispatcher, self.py_func.__qualname__)
            self._dispatcher = dispatcher
        return self._dispatcher

    def __call__(self, *args: Any) -> Any:
        return (self._dispatcher or self.compiled())(*args)

    def entry(self, *args: Any) -> Callable:
        """The compiled entry point for the types of ``args`` (compiling it if needed).

        It is called without numba's type dispatch (microseconds less per call): only for a
        caller that passes arguments of exactly these types every time (same dtypes, ndims,
        layouts).

        Parameters
        ----------
        *args
            Example arguments; only their numba types are used.

        Returns
        -------
        callable
            The compiled function for that signature.
        """
        d = self.compiled()
        sig = tuple(d.typeof_pyval(a) for a in args)
        if sig not in d.overloads:
            d.compile(sig)
        return d.overloads[sig].entry_point


def njit(fn: Callable | None = None, **options: Any) -> Callable:
    """Like ``numba.njit(fastmath=False, cache=True)``, compiled on first call.

    Use as ``@njit`` or ``@njit(parallel=False, ...)``; compiled functions may call each other.

    Parameters
    ----------
    fn : callable, optional
        The function to wrap (absent when used as ``@njit(...)``).
    **options
        Keyword arguments of ``numba.njit``.

    Returns
    -------
    LazyJit or callable
        A ``LazyJit`` (its ``.compiled()`` is the numba dispatcher), or, without ``fn``, a
        decorator that makes one.
    """
    if fn is None:
        return lambda f: njit(f, **options)
    return LazyJit(fn, options)
