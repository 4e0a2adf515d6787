"""The native kernels' on-disk cache (torchrc.jit on torchrc.cachedir): machine code is only
cached in, and loaded from, a private folder; an untrusted folder is refused (compiled in memory,
with a warning, nothing written there); damaged cache files are recompiled, never trusted.

Each case runs in a fresh interpreter: numba's cache folder is chosen once per process."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import torchrc

#: a module with one cached kernel; prints its result and the warnings torchrc gave
KERNEL = textwrap.dedent("""\
    import numpy as np
    from torchrc.jit import njit

    @njit
    def affine(x, a, b):
        out = np.empty_like(x)
        for i in range(x.shape[0]):
            out[i] = a * x[i] + b
        return out
""")
RUN = textwrap.dedent("""\
    import warnings
    import numpy as np
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        import kernel_mod
        y = kernel_mod.affine(np.arange(4.0), 3.0, 1.0)
    print("result", y.tolist())
    for w in caught:
        print("warning", type(w.message).__name__, w.message)
""")


def _run(tmp_path: Path, cache: Path, **env) -> str:
    src = tmp_path / "src"
    src.mkdir(exist_ok=True)
    (src / "kernel_mod.py").write_text(KERNEL)
    env = {**os.environ, "TORCHRC_CACHE": str(cache), **env,
           "PYTHONPATH": os.pathsep.join([str(src), str(Path(torchrc.__file__).parents[1])])}
    r = subprocess.run([sys.executable, "-c", RUN], capture_output=True, text=True, env=env,
                       timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "result [1.0, 4.0, 7.0, 10.0]" in r.stdout, r.stdout + r.stderr
    return r.stdout


def _cached(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.suffix in (".nbi", ".nbc")] if folder.exists() else []


def test_machine_code_is_cached_in_the_private_folder_only(tmp_path):
    cache = tmp_path / "cache"
    out = _run(tmp_path, cache)
    assert "warning" not in out
    folder = cache / "numba"
    assert stat.S_IMODE(folder.stat().st_mode) == 0o700
    assert stat.S_IMODE(cache.stat().st_mode) == 0o700
    assert _cached(folder), "nothing was cached"
    assert not _cached(tmp_path / "src"), "numba wrote its cache next to the source"
    # the second process loads it (same index files, no new entries)
    before = sorted(p.name for p in _cached(folder))
    _run(tmp_path, cache)
    assert sorted(p.name for p in _cached(folder)) == before


@pytest.mark.parametrize("case", ["group-writable", "parent-without-sticky-bit", "link"])
def test_an_untrusted_folder_is_not_used(tmp_path, case):
    cache = tmp_path / "cache"
    folder = cache / "numba"
    if case == "group-writable":
        folder.mkdir(parents=True, mode=0o700)
        cache.chmod(0o700)
        folder.chmod(0o770)
    elif case == "parent-without-sticky-bit":
        shared = tmp_path / "shared"
        shared.mkdir()
        shared.chmod(0o777)  # anyone could rename our cache folder and put theirs in its place
        cache = shared / "cache"
        folder = cache / "numba"
    else:
        real = tmp_path / "elsewhere"
        real.mkdir(mode=0o700)
        cache.mkdir(mode=0o700)
        folder.symlink_to(real)
    out = _run(tmp_path, cache)
    assert "warning TorchrcWarning numba cache disabled" in out, out
    assert not _cached(cache) and not _cached(tmp_path / "elsewhere")
    assert not _cached(tmp_path / "src")


@pytest.mark.parametrize("damage", ["junk", "truncated", "empty"])
def test_damaged_cache_files_are_recompiled(tmp_path, damage):
    cache = tmp_path / "cache"
    _run(tmp_path, cache)
    files = _cached(cache / "numba")
    assert files
    for f in files:
        data = f.read_bytes()
        f.write_bytes({"junk": b"not a cache entry" * 50, "truncated": data[: len(data) // 2],
                       "empty": b""}[damage])
    out = _run(tmp_path, cache)  # the right result, from freshly compiled code
    assert "warning TorchrcWarning numba cache entry of affine is damaged" in out, out
    assert "warning" not in _run(tmp_path, cache)  # the entry was rewritten: loads cleanly


def test_the_cache_can_be_turned_off(tmp_path):
    cache = tmp_path / "cache"
    _run(tmp_path, cache, TORCHRC_NUMBA_CACHE="0")
    assert not _cached(cache) and not _cached(tmp_path / "src")


def test_the_digest_follows_the_kernel_files_only(tmp_path):
    """numba checks a cached kernel against its own file only; a callee in another file changed
    must not load stale code, so the cache folder is named by the digest of every kernel file."""
    from torchrc.jit import kernel_digest

    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "a.py").write_text("from torchrc.jit import njit\n@njit\ndef f(x):\n    return g(x)\n")
    (pkg / "sub" / "b.py").write_text("from torchrc.jit import njit\n@njit\ndef g(x):\n    return x\n")
    (pkg / "plain.py").write_text("X = 1\n")
    first = kernel_digest(pkg)
    assert kernel_digest(pkg) == first and len(first) == 16
    (pkg / "plain.py").write_text("X = 2\n")  # not a kernel file: same cache
    assert kernel_digest(pkg) == first
    (pkg / "sub" / "b.py").write_text("from torchrc.jit import njit\n@njit\ndef g(x):\n    return 2 * x\n")
    changed = kernel_digest(pkg)
    assert changed != first  # the callee changed: a fresh cache folder
    assert kernel_digest() != changed  # torchrc's own files give their own digest


def test_the_cache_folder_is_the_digests_and_old_ones_are_pruned(tmp_path):
    from torchrc.jit import STALE_DAYS, kernel_digest

    cache = tmp_path / "cache"
    top = cache / "numba"
    old, recent = top / "0123456789abcdef", top / "fedcba9876543210"
    for folder in (old, recent):
        folder.mkdir(parents=True, mode=0o700)
        (folder / "x.nbi").write_bytes(b"")
    cache.chmod(0o700)
    top.chmod(0o700)
    long_ago = os.stat(old).st_mtime - (STALE_DAYS + 1) * 86400
    os.utime(old, (long_ago, long_ago))
    _run(tmp_path, cache)
    assert _cached(top / kernel_digest()), "nothing cached in the digest's folder"
    assert not old.exists(), "a folder unused for longer than STALE_DAYS was kept"
    assert recent.exists(), "a recently used folder of another version was removed"
    assert stat.S_IMODE((top / kernel_digest()).stat().st_mode) == 0o700
