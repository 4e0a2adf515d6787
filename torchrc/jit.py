"""numba's ``njit``, imported lazily and caching into torchrc's private cache folder.

``@njit`` marks a pure numpy function for compilation; nothing is imported or compiled until its
first call, so ``import torchrc`` does not load numba. Compiled code is cached
(``cache=True``) in ``private_dir("numba")`` (see :mod:`torchrc.cachedir`: owned by the user,
0700, no parent another user could swap), never next to the source. If the folder cannot be
trusted, functions still compile, without an on-disk cache, and a warning says why.

``TORCHRC_NUMBA_CACHE=0`` turns the on-disk cache off.
"""

from __future__ import annotations

import functools
import os
import warnings
from collections.abc import Callable
from typing import Any

from torchrc.errors import CacheError, TorchrcWarning

__all__ = ["njit", "numba"]


@functools.cache
def numba():  # noqa: ANN201 - the numba module
    """The numba module, with its cache folder pointed at torchrc's private one (first call)."""
    import numba as nb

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


def njit(fn: Callable | None = None, **options: Any) -> Callable:
    """Like ``numba.njit(fastmath=False, cache=True)``, compiled on first call.

    Use as ``@njit`` or ``@njit(parallel=False, ...)``. The wrapper's ``.compiled`` returns
    the numba dispatcher (compiling it if needed).
    """
    if fn is None:
        return lambda f: njit(f, **options)

    @functools.cache
    def compiled():
        cache = _cache_enabled()
        return numba().njit(cache=cache, **options)(fn)

    @functools.wraps(fn)
    def call(*args):
        return compiled()(*args)

    call.compiled = compiled
    call.py_func = fn
    return call
