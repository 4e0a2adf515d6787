"""The C kernel cache (torchrc.build): no swap of the folder, a compiler keyed by its binary, a
hanging compiler killed with its children."""

import os
import stat
import textwrap
import time

import pytest

from torchrc import build
from torchrc.errors import CacheError

SOURCE = "int rc_answer(void) { return 42; }\n"


def _src(tmp_path):
    src = tmp_path / "answer.c"
    src.write_text(SOURCE)
    return src


def test_a_cache_under_a_parent_others_can_write_is_refused(tmp_path, monkeypatch):
    shared = tmp_path / "shared"
    shared.mkdir()
    os.chmod(shared, 0o777)                    # no sticky bit: anyone may rename entries in it
    monkeypatch.setenv("TORCHRC_CACHE", str(shared / "cache"))
    with pytest.raises(CacheError, match="sticky"):
        build.cache_dir()
    os.chmod(shared, 0o777 | stat.S_ISVTX)     # /tmp-like: accepted
    assert build.cache_dir().is_dir()


def test_verified_files_are_opened_relative_to_the_checked_folder(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCHRC_CACHE", str(tmp_path / "c"))
    path, fd = build.compile_library(_src(tmp_path), "t")
    os.close(fd)
    folder = path.parent
    dfd = build._open_folder(folder)
    try:
        # the folder is swapped by path after it was opened: the descriptor still reads the original
        os.rename(folder, folder.with_name("hold"))
        evil = folder
        evil.mkdir(mode=0o700)
        (evil / path.name).write_bytes(b"evil")
        (evil / (path.name + ".sha256")).write_text(build.sha256_of(b"evil"))
        fd = build.open_verified(path, dfd)
        assert fd is not None
        with os.fdopen(fd, "rb") as f:
            assert f.read() != b"evil"
    finally:
        os.close(dfd)


def test_a_link_instead_of_a_library_is_not_loaded(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCHRC_CACHE", str(tmp_path / "c"))
    path, fd = build.compile_library(_src(tmp_path), "t")
    os.close(fd)
    target = tmp_path / "elsewhere.so"
    target.write_bytes(path.read_bytes())
    path.unlink()
    path.symlink_to(target)
    assert build.open_verified(path) is None   # rebuilt by the caller, never followed


def test_the_cache_is_keyed_on_the_resolved_compiler_binary(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCHRC_CACHE", str(tmp_path / "c"))
    real, fd = build.compile_library(_src(tmp_path), "t")
    os.close(fd)
    bindir = tmp_path / "bin"
    bindir.mkdir()
    wrapper = bindir / "cc"
    wrapper.write_text(textwrap.dedent(f"""\
        #!/bin/sh
        exec {os.path.realpath(__import__('shutil').which('cc'))} "$@"
        """))
    wrapper.chmod(0o755)
    monkeypatch.setenv("PATH", f"{bindir}:{os.environ['PATH']}")
    wrapped, fd = build.compile_library(_src(tmp_path), "t")
    os.close(fd)
    assert wrapped != real                      # the wrapper's builds never reach the real key


def test_a_hanging_compiler_is_killed_with_its_children(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCHRC_CACHE", str(tmp_path / "c"))
    pidfile = tmp_path / "child.pid"
    hang = tmp_path / "hangcc"
    hang.write_text(f"#!/bin/sh\nsleep 300 &\necho $! > {pidfile}\nwait\n")
    hang.chmod(0o755)
    monkeypatch.setenv("TORCHRC_CC", str(hang))
    monkeypatch.setenv("TORCHRC_CC_TIMEOUT", "2")
    with pytest.raises(RuntimeError, match="did not finish within 2 s"):
        build.compile_library(_src(tmp_path), "t")
    child = int(pidfile.read_text())
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        try:
            os.kill(child, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        pytest.fail(f"the compiler's child {child} still runs")
