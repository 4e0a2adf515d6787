"""Every ```python block in README.md and docs/**/*.md runs as written.

The blocks of one page run in order in one namespace (a page reads like a session), in a scratch
folder that holds what the pages assume a user has made: ``runs/paper/checkpoints/<kind>-seed0.ckpt``
(a quick fit here, tiny networks). A block that must not run (a server, a GPU, minutes of time, a
fragment) is marked by the line ``<!-- skip-run -->`` directly before its opening fence. New pages
are picked up automatically.
"""

from __future__ import annotations

import re
import shutil
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SKIP = "<!-- skip-run -->"
FENCE = re.compile(r"^(\s*)```\s*(\S*)\s*$")


def pages() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def python_blocks(text: str) -> list[tuple[int, str]]:
    """(first line number, source) of each ```python block not marked ``<!-- skip-run -->``."""
    blocks, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, lang, start = m.group(1), m.group(2).lower(), i
        i += 1
        body = []
        while i < len(lines) and not (FENCE.match(lines[i]) and not FENCE.match(lines[i]).group(2)):
            body.append(lines[i][len(indent):] if lines[i].startswith(indent) else lines[i])
            i += 1
        i += 1
        previous = next((ln.strip() for ln in reversed(lines[:start]) if ln.strip()), "")
        if lang in ("python", "py") and previous != SKIP:
            blocks.append((start + 2, "\n".join(body)))
    return blocks


def test_block_extraction():
    text = ("a\n```python\nx = 1\n```\n\n<!-- skip-run -->\n```python\nserver()\n```\n"
            "```bash\nmake test\n```\n- item\n\n  ```python\n  y = x + 1\n  ```\n")
    assert python_blocks(text) == [(3, "x = 1"), (16, "y = x + 1")]


# kind -> `torchrc fit` arguments for a tiny, quick model (the configs' own models, made small)
TINY = {
    "reservoir": ["--model.init_args.n_reservoir", "30", "--model.init_args.learn_cycles", "1",
                  "--trainer.max_epochs", "1"],
    "mlp": ["--trainer.max_epochs", "1", "--model.init_args.hidden", "[16]"],
}


@pytest.fixture(scope="session")
def checkpoints(tmp_path_factory) -> Path:
    """``runs/paper/checkpoints/{reservoir,mlp}-seed0.ckpt``, as ``torchrc reproduce`` names them."""
    from torchrc.cli import main

    root = tmp_path_factory.mktemp("docs-ckpts")
    out = root / "runs" / "paper" / "checkpoints"
    out.mkdir(parents=True)
    for kind, args in TINY.items():
        fit_dir = root / f"fit-{kind}"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            assert main(["fit", "--config", kind, "--trainer.default_root_dir", str(fit_dir),
                         "--trainer.enable_progress_bar", "false", *args]) in (0, None)
        shutil.copy(next(fit_dir.rglob(f"{kind}-*.ckpt")), out / f"{kind}-seed0.ckpt")
        shutil.rmtree(fit_dir)
    return root / "runs"


@pytest.mark.slow
@pytest.mark.parametrize("page", pages(), ids=lambda p: str(p.relative_to(ROOT)))
def test_page_runs(page, checkpoints, tmp_path, monkeypatch):
    blocks = python_blocks(page.read_text(encoding="utf-8"))
    if not blocks:
        pytest.skip("no python block")
    shutil.copytree(checkpoints, tmp_path / "runs")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "__docs__"}
    for line, source in blocks:
        code = compile(source, f"{page.relative_to(ROOT)}:{line}", "exec")
        try:
            exec(code, namespace)
        except Exception as exc:
            raise AssertionError(f"{page.relative_to(ROOT)}, block at line {line}: "
                                 f"{type(exc).__name__}: {exc}") from exc
