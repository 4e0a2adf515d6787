"""numba's ``njit``, imported lazily and caching into torchrc's private cache folder.

``@njit`` marks a pure numpy function for compilation; nothing is imported or compiled until its
first call, so ``import torchrc`` does not load numba. Compiled code is cached
(``cache=True``) in ``private_dir("numba")`` (see :mod:`torchrc.cachedir`: owned by the user,
0700, no parent another user could swap), never next to the source. If the folder cannot be
trusted, functions still compile, without an on-disk cache, and a warning says why. A damaged
cache entry (unreadable index or data file) is dropped and recompiled, with a warning.

``TORCHRC_NUMBA_CACHE=0`` turns the on-disk cache off.
"""

from __future__ import annotations

import functools
import os
import warnings
from collections.abc import Callable
from typing import Any

from torchrc.errors import CacheError, TorchrcWarning

__all__ = ["LazyJit", "njit", "numba"]


@functools.cache
def numba():  # noqa: ANN201 - the numba module
    """The numba module (first call imports it and teaches it the lazy wrappers' type)."""
    import numba as nb
    from numba.core import types
    from numba.core.typing.typeof import typeof_impl

    # a LazyJit referenced from another compiled function is typed as its dispatcher, so the
    # kernels can call each other (compiling the callee on demand)
    typeof_impl.register(LazyJit)(lambda val, c: types.Dispatcher(val.compiled()))
    return nb


@functools.cache
def _cache_enabled() -> bool:
    if os.environ.get("TORCHRC_NUMBA_CACHE", "1") == "0":
        return False
    from torchrc.cachedir import private_dir

    try:
        folder = private_dir("numba")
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
    """A function compiled by numba on first call (see :func:`njit`); callable from Python and
    from other compiled functions. ``compiled()`` returns the numba dispatcher, ``py_func`` the
    Python function."""

    def __init__(self, fn: Callable, options: dict) -> None:
        functools.update_wrapper(self, fn)
        self.py_func, self._options, self._dispatcher = fn, options, None

    def compiled(self):  # noqa: ANN201 - a numba dispatcher
        if self._dispatcher is None:
            cache = _cache_enabled()
            dispatcher = numba().njit(cache=cache, **self._options)(self.py_func)
            if cache:
                _guard_cache(dispatcher, self.py_func.__qualname__)
            self._dispatcher = dispatcher
        return self._dispatcher

    def __call__(self, *args):
        return (self._dispatcher or self.compiled())(*args)

    def entry(self, *args) -> Callable:
        """The compiled entry point for the types of ``args`` (compiling it if needed): called
        without numba's type dispatch (microseconds less per call). Only for a caller that
        passes arguments of exactly these types every time (same dtypes, ndims, layouts)."""
        d = self.compiled()
        sig = tuple(d.typeof_pyval(a) for a in args)
        if sig not in d.overloads:
            d.compile(sig)
        return d.overloads[sig].entry_point


def njit(fn: Callable | None = None, **options: Any) -> Callable:
    """Like ``numba.njit(fastmath=False, cache=True)``, compiled on first call.

    Use as ``@njit`` or ``@njit(parallel=False, ...)``. Returns a :class:`LazyJit`: its
    ``.compiled()`` returns the numba dispatcher (compiling it if needed); compiled functions
    may call each other.
    """
    if fn is None:
        return lambda f: njit(f, **options)
    return LazyJit(fn, options)
