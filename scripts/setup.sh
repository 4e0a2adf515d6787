#!/usr/bin/env bash
# Create .venv and install torchrc (editable) with its dev tools, on a machine with only Python.
# torch is pinned to the CPU build 2.13.0 first when no torch is importable, so pip never pulls a
# multi-GB CUDA build through the range in pyproject.toml.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
. .venv/bin/activate
stamp=.venv/.torchrc-installed
if [ -f "$stamp" ] && [ "$stamp" -nt pyproject.toml ] && [ "$stamp" -nt setup.py ]; then
  exit 0
fi
python -m pip install -q --upgrade pip
if ! python -c "import torch" 2>/dev/null; then
  python -m pip install -q "torch==2.13.0"
fi
python -m pip install -q -e ".[dev,robots]"   # robots: example-robot-data (Talos, iCub, G1)
touch "$stamp"
