"""SIGTERM / SIGINT: a command stops promptly, leaves nothing half-written, and reproduce continues."""

import json
import signal
import subprocess
import sys
import time

from torchrc.paper.outputs import MANIFEST


def _reproduce(out):
    return [sys.executable, "-m", "torchrc.cli", "reproduce", "--quick", "--models", "mlp",
            "--seeds", "2", "--no-hybrid", "--no-progress", "--out", str(out)]


def test_sigterm_stops_reproduce_and_a_rerun_continues(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen(_reproduce(out), cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    record = out / "resume.json"
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline and proc.poll() is None:
        if record.is_file() and "mlp-seed0.ckpt" in record.read_text():
            break
        time.sleep(0.1)
    assert proc.poll() is None, proc.communicate()[1][-2000:]
    proc.send_signal(signal.SIGTERM)           # seed 0 saved; its sweeps or seed 1 are running
    _, err = proc.communicate(timeout=120)     # a hang guard, not a timing
    assert proc.returncode == 128 + signal.SIGTERM, err[-2000:]
    assert "stopped by SIGTERM" in err
    assert not (out / "report.md").exists()    # nothing that looks complete
    assert not (out / "checkpoints" / "mlp-seed1.ckpt").exists()
    assert not [p for p in out.rglob("*.tmp")]  # no half-written file under any name
    assert "checkpoints/mlp-seed0.ckpt" in json.loads((out / MANIFEST).read_text())["files"]
    seed0 = (out / "checkpoints" / "mlp-seed0.ckpt").read_bytes()

    again = subprocess.run(_reproduce(out), cwd=tmp_path, capture_output=True,
                           text=True, timeout=900)
    assert again.returncode == 0, again.stderr[-3000:]
    assert "mlp seed 0: reusing mlp-seed0.ckpt" in again.stdout
    assert "mlp seed 1: reusing" not in again.stdout
    assert (out / "checkpoints" / "mlp-seed0.ckpt").read_bytes() == seed0
    assert (out / "checkpoints" / "mlp-seed1.ckpt").is_file()
    assert "mlp-ensemble" in (out / "report.md").read_text()


def test_a_finished_run_is_not_reused(tmp_path, monkeypatch):
    """Only a stopped run continues: a folder with report.md is rerun from scratch."""
    from torchrc.paper.reproduce import RESUME, _resumable

    out = tmp_path / "o"
    (out / "checkpoints").mkdir(parents=True)
    (out / "checkpoints" / "mlp-seed0.ckpt").write_bytes(b"x")
    (out / RESUME).write_text(json.dumps({"mlp-seed0.ckpt": {"key": {}, "train_s": 1.0}}))
    (out / MANIFEST).write_text(json.dumps({"files": []}))
    assert set(_resumable(out)) == {"mlp-seed0.ckpt"}
    (out / "report.md").write_text("done")
    assert _resumable(out) == {}


def test_sigterm_stops_fit_with_one_clear_line(tmp_path):
    """``torchrc fit`` stops on SIGTERM (exit 143) with one line saying so, no traceback, and its
    checkpoint folder holds no half-written file."""
    import threading

    root = tmp_path / "fit"
    proc = subprocess.Popen([sys.executable, "-m", "torchrc.cli", "fit", "--config", "mlp",
                             "--trainer.max_epochs", "100000", "--trainer.logger", "false",
                             "--trainer.enable_progress_bar", "false",
                             f"--trainer.default_root_dir={root}"], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out, started = [], threading.Event()

    def read():
        for line in proc.stdout:
            out.append(line)
            if "GPU available" in line:            # Lightning's trainer is set up
                started.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    assert started.wait(600), "".join(out)[-2000:]
    time.sleep(3.0)                                # into the training loop
    assert proc.poll() is None, "".join(out)[-2000:]
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=120)                         # a hang guard, not a timing
    reader.join(10)
    text = "".join(out)
    assert proc.returncode == 128 + signal.SIGTERM, text[-2000:]
    assert "torchrc fit: stopped by SIGTERM" in text and "Traceback" not in text
    assert not [p for p in root.rglob("*") if p.name.endswith((".tmp", ".part"))]


_SWALLOWER = """
import sys, time
import torchrc.cli as cli

def swallow(rest):
    # what a C callback does to the KeyboardInterrupt our handler raises: print it and go on
    deadline = None
    while True:
        try:
            if deadline is None:
                deadline = time.monotonic() + 60      # bounded: ends by itself
                print("ready", flush=True)            # the handlers are in place now
            while time.monotonic() < deadline:
                time.sleep(0.1)
            return
        except KeyboardInterrupt:
            print("swallowed", flush=True)


cli._sweep = swallow
sys.exit(cli.main(["sweep"]))
"""


def test_a_swallowed_interrupt_still_stops_the_command(tmp_path):
    """An interrupt dropped inside native code (numba's compiler calls back into Python, and an
    exception raised there is printed and ignored) must not leave the command running: the
    watchdog exits with the signal's code and the stop line; the command's own end would be 0."""
    import os

    env = {**os.environ, "TORCHRC_STOP_GRACE": "1"}
    proc = subprocess.Popen([sys.executable, "-c", _SWALLOWER], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=120)   # a hang guard, not a timing
    assert "swallowed" in out
    assert proc.returncode == 128 + signal.SIGTERM, (out, err)
    assert "torchrc sweep: stopped by SIGTERM" in err


def test_the_watchdog_stands_down_when_main_returns(monkeypatch):
    """In-process callers (a notebook, a test) survive: once ``main`` has returned after a
    signal, the watchdog does not end the process later."""
    import os

    import torchrc.cli as cli

    monkeypatch.setenv("TORCHRC_STOP_GRACE", "0.3")

    def interrupted(rest):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(5)                          # the handler raises here

    monkeypatch.setattr(cli, "_sweep", interrupted)
    assert cli.main(["sweep"]) == 128 + signal.SIGINT
    time.sleep(1.0)                            # longer than the grace: we are still alive
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_second_signal_ends_the_command_at_once(tmp_path):
    """Ctrl+C twice: the second one does not wait for the grace period (here 600 s)."""
    import os

    env = {**os.environ, "TORCHRC_STOP_GRACE": "600"}
    proc = subprocess.Popen([sys.executable, "-c", _SWALLOWER], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    proc.send_signal(signal.SIGINT)
    assert proc.stdout.readline().strip() == "swallowed"
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)   # without the second signal: 60 s, then exit 0
    assert proc.returncode == 128 + signal.SIGINT, (out, err)
    assert "torchrc sweep: stopped by SIGINT" in err
