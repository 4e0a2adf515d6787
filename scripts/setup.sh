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
# PostgreSQL server binaries for the shared-study tests (initdb, pg_ctl) and headless Chromium for
# the viewer's browser tests (Debian's packages); allowed to fail: the tests skip with the reason.
apt_pkgs=""
if ! command -v initdb >/dev/null 2>&1 && ! ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1; then
  apt_pkgs="postgresql"
fi
command -v chromium >/dev/null 2>&1 || apt_pkgs="$apt_pkgs chromium"
if [ -n "$apt_pkgs" ]; then
  SUDO=""; [ "$(id -u)" = 0 ] || SUDO="sudo -n"
  if command -v apt-get >/dev/null 2>&1; then
    { $SUDO apt-get update -qq && $SUDO apt-get install -y -qq $apt_pkgs; } >/dev/null 2>&1 \
      || echo "setup: could not install$apt_pkgs (apt-get); their tests will be skipped"
  fi
fi
touch "$stamp"
