"""Output folders: the manifest claims only what torchrc wrote (with digests), reruns delete only
verified outputs, links are never written through, one run at a time, recovery after SIGKILL."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap

import pytest

from torchrc.atomic import atomic_path, atomic_write
from torchrc.errors import OutputBusyError, OutputPathError
from torchrc.paper.outputs import LOCK, MANIFEST, OutputFolder


def _records(out):
    return json.loads((out / MANIFEST).read_text())


def test_rerun_keeps_files_created_or_edited_during_and_after_a_run(tmp_path):
    out = tmp_path / "proj"
    with OutputFolder(out, "test", planned=["rows.csv", "figures/a.png"]):
        atomic_write(out / "rows.csv", "v1")
        (out / "src").mkdir()
        (out / "src" / "main.py").write_text("print(1)")           # the user, during the run
        (out / "my-notes.txt").write_text("notes")
        (out / "checkpoints").mkdir()
        (out / "checkpoints" / "finetuned.ckpt").write_bytes(b"weights")
        atomic_write(out / "figures" / "a.png", "a1")
    m = _records(out)
    assert m["status"] == "complete"
    assert sorted(m["files"]) == ["figures/a.png", "rows.csv"]      # only what torchrc wrote
    assert len(m["files"]["rows.csv"]["sha256"]) == 64 and m["files"]["rows.csv"]["size"] == 2
    (out / "figures" / "a.png").write_text("the user's edit")        # an output edited later
    with OutputFolder(out, "test", planned=["rows.csv"]):
        assert not (out / "rows.csv").exists()                      # verified: removed
        atomic_write(out / "rows.csv", "v2")
    assert (out / "src" / "main.py").read_text() == "print(1)"
    assert (out / "my-notes.txt").read_text() == "notes"
    assert (out / "checkpoints" / "finetuned.ckpt").read_bytes() == b"weights"
    assert (out / "figures" / "a.png").read_text() == "the user's edit"
    assert list(_records(out)["files"]) == ["rows.csv"]
    with pytest.raises(FileExistsError, match="changed since"):      # it would be replaced
        OutputFolder(out, "test", planned=["figures/a.png"]).check()


def test_a_crafted_or_stale_manifest_deletes_nothing(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "thesis.tex").write_text("mine")
    fake = {"sha256": "0" * 64, "size": 4}
    (out / MANIFEST).write_text(json.dumps({"tool": "x", "status": "complete",
                                            "files": {"thesis.tex": fake}}))
    with OutputFolder(out, "test", planned=["rows.csv"]):
        pass
    assert (out / "thesis.tex").read_text() == "mine"
    # the manifest format of earlier versions (names only): nothing verifiable, refused
    (out / MANIFEST).write_text(json.dumps({"tool": "x", "status": "complete",
                                            "files": ["thesis.tex"]}))
    with pytest.raises(ValueError, match="no content digests"):
        with OutputFolder(out, "test", planned=["rows.csv"]):
            pass
    assert (out / "thesis.tex").read_text() == "mine"
    for files in ({"../outside.txt": fake}, {"/etc/passwd": fake}, {"a": {"sha256": 1}}):
        (out / MANIFEST).write_text(json.dumps({"files": files}))
        with pytest.raises(ValueError, match="not a usable torchrc manifest"):
            OutputFolder(out, "test").check()


def test_deeply_nested_manifest_is_one_clear_error(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / MANIFEST).write_text('{"files": ' + "[" * 200_000 + "]" * 200_000 + "}")
    with pytest.raises(ValueError, match="nested too deeply"):
        OutputFolder(out, "test").check()


def test_no_write_through_a_symlinked_subfolder(tmp_path):
    user = tmp_path / "user"
    user.mkdir()
    (user / "a.png").write_text("the user's")
    out = tmp_path / "out"
    with OutputFolder(out, "test", planned=["rows.csv"]):
        atomic_write(out / "rows.csv", "x")
    (out / "figures").symlink_to(user)
    with pytest.raises(OutputPathError, match="symbolic link"):      # refused before the run
        with OutputFolder(out, "test", planned=["figures/a.png"]):
            pass
    with OutputFolder(out, "test", planned=["rows.csv"]):
        with pytest.raises(OutputPathError, match="symbolic link"):  # and at the write
            atomic_write(out / "figures" / "a.png", "evil")
        with pytest.raises(OutputPathError, match="symbolic link"):
            with atomic_path(out / "figures" / "deep" / "b.png") as tmp:
                tmp.write_text("evil")
        with pytest.raises(OutputPathError, match="leaves the output folder"):
            atomic_write(out / "sub" / ".." / ".." / "escaped.txt", "evil")
    assert sorted(p.name for p in user.iterdir()) == ["a.png"]
    assert (user / "a.png").read_text() == "the user's"
    assert not (tmp_path / "escaped.txt").exists()


def test_two_runs_into_one_folder_are_refused(tmp_path):
    out = tmp_path / "o"
    with OutputFolder(out, "first", planned=["rows.csv"]):
        with pytest.raises(OutputBusyError, match="in use by another torchrc run"):
            with OutputFolder(out, "second", planned=["rows.csv"]):
                pass
        atomic_write(out / "rows.csv", "first")
    assert _records(out)["tool"] == "first" and (out / "rows.csv").read_text() == "first"
    with OutputFolder(out, "third", planned=["rows.csv"]):       # released at the end
        pass


def test_two_processes_into_one_folder_are_refused(tmp_path):
    out = tmp_path / "o"
    code = textwrap.dedent(f"""
        import sys, time
        from torchrc.paper.outputs import OutputFolder
        with OutputFolder({str(out)!r}, "holder"):
            print("locked", flush=True)
            sys.stdin.readline()
    """)
    p = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "locked"
        with pytest.raises(OutputBusyError):
            with OutputFolder(out, "second"):
                pass
    finally:
        p.communicate("\n", timeout=60)
    with OutputFolder(out, "third"):
        pass


def test_recovery_after_sigkill(tmp_path):
    out = tmp_path / "o"
    planned = ["checkpoints/esn-seed0.ckpt", "tb/esn/seed0/hparams.yaml", "report.md"]
    code = textwrap.dedent(f"""
        import os, signal
        from pathlib import Path
        from torchrc.atomic import atomic_write
        from torchrc.paper.outputs import OutputFolder
        out = Path({str(out)!r})
        OutputFolder(out, "test", planned={planned!r}).__enter__()
        atomic_write(out / "tb/esn/seed0/hparams.yaml", "lr: 0.1\\n")
        atomic_write(out / "checkpoints/esn-seed0.ckpt", b"weights")
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    assert subprocess.run([sys.executable, "-c", code]).returncode == -signal.SIGKILL
    m = _records(out)
    assert m["status"] == "running"
    assert sorted(m["files"]) == planned[:2]                   # recorded when written
    for _ in range(2):                                           # the rerun, and the one after
        with OutputFolder(out, "test", planned=planned) as f:
            assert not (out / planned[0]).exists() and not (out / planned[1]).exists()
            atomic_write(out / planned[1], "lr: 0.1\n")
            atomic_write(out / planned[0], b"weights")
            atomic_write(out / "report.md", "done")
        assert sorted(f.written()) == sorted(planned)
        assert _records(out)["status"] == "complete"


def test_streamed_event_files_are_recorded_with_digests(tmp_path):
    from torch.utils.tensorboard import SummaryWriter

    out = tmp_path / "o"
    with OutputFolder(out, "test"):
        w = SummaryWriter(str(out / "tb" / "m"))
        w.add_scalar("x", 1.0, 0)
        w.close()
        (out / "tb" / "m" / "user.txt").write_text("mine")
    names = list(_records(out)["files"])
    assert len(names) == 1 and "events.out.tfevents" in names[0]
    with OutputFolder(out, "test"):
        assert not (out / names[0]).exists()
    assert (out / "tb" / "m" / "user.txt").read_text() == "mine"


def test_lock_file_is_not_left_in_a_refused_folder(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("x")
    with pytest.raises(FileExistsError):
        with OutputFolder(out, "test"):
            pass
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    assert not (out / LOCK).exists()


def test_atomic_writes_use_fresh_temporary_files(tmp_path):
    target = tmp_path / "m.pt"
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    for name in ("m.pt.tmp", ".m.pt.tmp"):
        (tmp_path / name).symlink_to(victim)
    (tmp_path / "m.pt.json.tmp").write_text("a user's file")
    atomic_write(target, b"model")
    with atomic_path(tmp_path / "m.pt.json") as tmp:
        tmp.write_text("{}")
    assert victim.read_text() == "precious"
    assert (tmp_path / "m.pt.json.tmp").read_text() == "a user's file"
    assert target.read_bytes() == b"model" and (tmp_path / "m.pt.json").read_text() == "{}"
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")
                and p.name not in ("m.pt.tmp", ".m.pt.tmp", "m.pt.json.tmp")]
    with pytest.raises(RuntimeError):                       # a failing writer leaves nothing
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("writer failed")
    assert target.read_bytes() == b"model"


def test_demo_does_not_overwrite_robot_png_without_asking(tmp_path, capsys):
    from torchrc.cli import main

    (tmp_path / "robot.png").write_bytes(b"the user's picture")
    assert main(["demo", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "exists" in err and "--overwrite" in err and len(err.strip().splitlines()) == 1
    assert (tmp_path / "robot.png").read_bytes() == b"the user's picture"
    assert main(["demo", "--out", str(tmp_path), "--overwrite"]) == 0
    assert (tmp_path / "robot.png").read_bytes()[:4] == b"\x89PNG"
