"""No shared cache trusted: the private cache folder rules (torchrc.cachedir) and the data cache
entries (owner, mode, digest, a forward-kinematics check of a sample of the cached ground truth)."""

from __future__ import annotations

import contextlib
import hashlib
import io
import os
import shutil
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import pytest
import torch

import torchrc
import torchrc.data.cache as cache_mod
from torchrc import cachedir
from torchrc.data import training_pattern, training_set
from torchrc.errors import CacheError, TorchrcWarning

NOBODY = 65534


def _as_nobody_possible() -> str:
    """'' when this process can run a command as uid 65534, else why not."""
    if os.getuid() != 0:
        return "needs root to switch to a second uid (setpriv --reuid=65534)"
    if shutil.which("setpriv") is None:
        return "setpriv is not installed"
    r = subprocess.run(["setpriv", f"--reuid={NOBODY}", f"--regid={NOBODY}", "--clear-groups",
                        "true"], capture_output=True)
    return "" if r.returncode == 0 else f"setpriv failed: {r.stderr.decode().strip()}"


def _as_nobody(code: str, home: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "HOME": str(home), "MPLCONFIGDIR": str(home / "mpl"),
           "PYTHONPATH": str(Path(torchrc.__file__).parents[1])}
    return subprocess.run(["setpriv", f"--reuid={NOBODY}", f"--regid={NOBODY}", "--clear-groups",
                           sys.executable, "-c", code], capture_output=True, text=True, env=env,
                          timeout=300)


@pytest.fixture
def shared_tmp():
    """A folder both this uid and uid 65534 can reach (pytest's tmp_path is 0700)."""
    d = Path(tempfile.mkdtemp(prefix="torchrc-trust-"))
    d.chmod(0o755)
    yield d
    shutil.rmtree(d, ignore_errors=True)


# ---------------------------------------------------------------------- torchrc.cachedir
def test_parent_writable_by_others_without_sticky_bit_is_refused(tmp_path, monkeypatch):
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    monkeypatch.setenv("TORCHRC_CACHE", str(shared / "torchrc"))
    with pytest.raises(CacheError, match="without the sticky bit"):
        cachedir.private_dir("data")
    shared.chmod(0o1777)                                   # like /tmp: others cannot swap ours
    assert cachedir.private_dir("data") == shared / "torchrc" / "data"


def test_cache_folder_that_is_a_link_is_refused(tmp_path, monkeypatch):
    real = tmp_path / "real"
    real.mkdir(mode=0o700)
    (tmp_path / "c").mkdir(mode=0o700)
    (tmp_path / "c" / "data").symlink_to(real)
    monkeypatch.setenv("TORCHRC_CACHE", str(tmp_path / "c"))
    with pytest.raises(CacheError, match="link"):
        cachedir.private_dir("data")


def test_cache_folder_writable_by_others_is_refused(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCHRC_CACHE", str(tmp_path / "c"))
    folder = cachedir.private_dir("data")
    folder.chmod(0o770)
    with pytest.raises(CacheError, match="writable by group or others"):
        cachedir.private_dir("data")


def test_cache_owned_by_another_uid_is_refused_as_that_uid(shared_tmp):
    why = _as_nobody_possible()
    if why:
        pytest.skip(f"cross-user case not run: {why}")
    root = shared_tmp / "cache"
    (root / "data").mkdir(parents=True, mode=0o700)          # this uid's cache...
    root.chmod(0o755)
    code = (f"import os; os.environ['TORCHRC_CACHE'] = {str(root)!r}\n"
            "from torchrc import cachedir\n"
            "from torchrc.errors import CacheError\n"
            "try:\n    cachedir.private_dir('data', create=False)\nexcept CacheError as e:\n"
            "    print('refused:', e)\nelse:\n    print('trusted')\n")
    r = _as_nobody(code, shared_tmp)
    assert "refused:" in r.stdout and "owned by uid 0" in r.stdout, r.stdout + r.stderr


def test_data_cache_planted_by_another_uid_is_refused(shared_tmp):
    """Another user prepares a cache folder (theirs, world-writable) holding a crafted entry: the
    victim refuses the folder instead of loading from it."""
    why = _as_nobody_possible()
    if why:
        pytest.skip(f"cross-user case not run: {why}")
    pub = shared_tmp / "pub"
    pub.mkdir()
    pub.chmod(0o1777)                                        # a shared folder like /tmp
    planted = pub / "planted"
    code = ("import os, pathlib\n"
            f"p = pathlib.Path({str(planted)!r}); p.mkdir(mode=0o777); p.chmod(0o777)\n"
            "(p / 'training_set-0000.pt').write_bytes(b'evil')\n")
    r = _as_nobody(code, shared_tmp)
    assert r.returncode == 0, r.stderr
    assert planted.stat().st_uid == NOBODY
    robot = torchrc.load_robot("asimo")
    with pytest.raises(CacheError, match=f"owned by uid {NOBODY}"):
        training_set(robot, pattern=training_pattern(n=4), cache_dir=planted)


# ---------------------------------------------------------------------- data cache entries
@pytest.fixture(scope="module")
def robot():
    return torchrc.load_robot("asimo")


def _entry(folder: Path) -> Path:
    (entry,) = folder.glob("training_set-*.pt")
    return entry


def _rewrite(entry: Path, change) -> None:
    """Rewrite an entry as an attacker with write access would: same key, a valid digest."""
    head, _, payload = entry.read_bytes().partition(b"\n")
    data = torch.load(io.BytesIO(payload), weights_only=True)
    change(data)
    buf = io.BytesIO()
    torch.save(data, buf)
    p = buf.getvalue()
    entry.write_bytes(b"torchrc-cache 1 " + hashlib.sha256(p).hexdigest().encode() + b"\n" + p)


def _fresh(robot, folder):
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        ts = training_set(robot, pattern=training_pattern(n=4), cache_dir=folder)
    return ts, [str(x.message) for x in w if issubclass(x.category, TorchrcWarning)]


def test_tampered_ground_truth_fails_the_fk_check(robot, tmp_path):
    folder = tmp_path / "cache"
    good, _ = _fresh(robot, folder)
    assert _fresh(robot, folder)[0].from_cache
    _rewrite(_entry(folder), lambda d: d["d"].add_(0.3))     # 0.3 rad on every joint target
    ts, msgs = _fresh(robot, folder)
    assert not ts.from_cache and torch.equal(ts.d, good.d)
    assert any("forward kinematics" in m for m in msgs), msgs
    _rewrite(_entry(folder), lambda d: d["targets"].add_(0.01))
    ts, msgs = _fresh(robot, folder)
    assert not ts.from_cache and any("targets or offsets" in m for m in msgs), msgs


@pytest.mark.parametrize("attack", ["byte", "mode", "link", "no-digest"])
def test_untrusted_entries_are_regenerated(robot, tmp_path, attack):
    folder = tmp_path / "cache"
    good, _ = _fresh(robot, folder)
    entry = _entry(folder)
    if attack == "byte":
        raw = bytearray(entry.read_bytes())
        raw[-100] ^= 0x01
        entry.write_bytes(bytes(raw))
        why = "do not match its digest"
    elif attack == "mode":
        entry.chmod(0o666)
        why = "writable by group or others"
    elif attack == "link":
        other = tmp_path / "elsewhere.pt"
        entry.rename(other)
        entry.symlink_to(other)
        why = "link is refused"
    else:
        _, _, payload = entry.read_bytes().partition(b"\n")
        entry.write_bytes(payload)                           # a plain torch.save file
        why = "no digest line"
    ts, msgs = _fresh(robot, folder)
    assert not ts.from_cache and torch.equal(ts.d, good.d)
    assert any(why in m for m in msgs), msgs
    assert _fresh(robot, folder)[0].from_cache               # rewritten, trusted again


def test_entry_owned_by_another_uid_is_regenerated(robot, tmp_path):
    if os.getuid() != 0:
        pytest.skip("cross-user case not run: needs root to chown an entry to uid 65534")
    folder = tmp_path / "cache"
    _fresh(robot, folder)
    os.chown(_entry(folder), NOBODY, NOBODY)
    ts, msgs = _fresh(robot, folder)
    assert not ts.from_cache and any(f"owned by uid {NOBODY}" in m for m in msgs), msgs


def test_full_disk_while_writing_the_cache_warns_and_returns_the_data(robot, tmp_path,
                                                                     monkeypatch):
    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full on this machine")

    @contextlib.contextmanager
    def full_disk(path, **kw):
        yield Path("/dev/full")                               # every write: ENOSPC

    monkeypatch.setattr(cache_mod, "atomic_path", full_disk)
    ts, msgs = _fresh(robot, tmp_path / "cache")
    assert len(ts) == 4 * 4 and not ts.from_cache
    assert any("No space left on device" in m for m in msgs), msgs


def test_entries_are_private(robot, tmp_path):
    folder = tmp_path / "cache"
    _fresh(robot, folder)
    assert (_entry(folder).stat().st_mode & 0o777) == 0o600
    assert (folder.stat().st_mode & 0o777) == 0o700
